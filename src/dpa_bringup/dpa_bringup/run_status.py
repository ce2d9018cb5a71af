"""Writing run.json (the record and its reader: dpa_msgs_py.run_status), so a sweep can skip
what is finished.

Written atomically when a run starts ("running") and when it ends ("finished"), with the
commit of the code that ran it (the report's protocol names it), the machines it ran on and
its env-steps.
"""

from __future__ import annotations

import functools
import json
import platform
import subprocess
import time
from dataclasses import asdict
from pathlib import Path

from dpa_learner.atomic_file import write_atomic
from dpa_msgs_py import contract, float_kernels
from dpa_msgs_py.run_status import RunStatus

RUNNING, FINISHED = contract.RUN_RUNNING, contract.RUN_FINISHED


def source_commit() -> str:
    """The commit of the code running now ('-dirty' with uncommitted changes)."""
    try:
        done = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--abbrev=12"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return done.stdout.strip() if done.returncode == 0 else ""


@functools.cache  # a process does not change machines; run.json is written every checkpoint
def this_machine() -> str:
    """What makes a run's floating-point numbers besides its code, config (torch's threads
    included) and seed: the CPU, the kernels torch runs on it (`dpa_msgs_py.float_kernels`),
    and the versions of torch, MuJoCo and NumPy."""
    import mujoco
    import numpy
    import torch

    cpu = _cpu()
    return (
        f"{cpu}; torch {torch.__version__} ({float_kernels.describe()}); "
        f"mujoco {mujoco.__version__}; numpy {numpy.__version__}"
    )


def _cpu() -> str:
    """The CPU's model name with its family, model and stepping: a virtual machine may name
    CPUs of several generations alike ("AMD EPYC"), whose kernels may give a seed other numbers."""
    fields: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if not line.strip():
                break  # the first processor's block is enough
            key, _, value = line.partition(":")
            fields.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    name = fields.get("model name", platform.machine())
    ids = [f"{key} {fields[key]}" for key in ("cpu family", "model", "stepping") if key in fields]
    return f"{name} ({', '.join(ids)})" if ids else name


def write_status(run_dir: Path, status: RunStatus) -> None:
    """run.json, atomically; the machine writing it is added to its machines if it is not
    the last one there (a run resumed elsewhere names both)."""
    if status.machines[-1:] != [machine := this_machine()]:
        status.machines.append(machine)
    status.updated = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    text = json.dumps(asdict(status), indent=2) + "\n"
    write_atomic(run_dir / contract.RUN_FILE, lambda f: f.write(text.encode()))
