"""run.json, a run folder's state: its typed record, its reader and its writer.

`dpa train` and `dpa up` write it atomically when a run starts ("running"), at every
checkpoint and when it ends ("finished"), with the commit of the code that ran it, the
machines it ran on and its env-steps; sweeps read it to skip what is finished, the archive
and the report to take only finished runs.
"""

from __future__ import annotations

import functools
import json
import platform
import subprocess
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

from dpa_msgs_py import contract
from dpa_runtime import float_kernels
from dpa_runtime.atomic_file import write_atomic
from dpa_runtime.state_file import read_json


@dataclass
class RunStatus:
    state: str  # contract.RUN_RUNNING or contract.RUN_FINISHED
    commit: str  # `git describe --always --dirty` of the source tree, "" outside a checkout
    env_steps: int = 0
    total_env_steps: int = 0
    wall_s: float = 0.0
    resumes: int = 0  # times the run went on from its checkpoint
    updated: str = ""  # UTC time of this write
    # Every machine it ran on, in order (this_machine). A seed gives the
    # same numbers only on the same kind: another CPU's float kernels make another run.
    machines: list[str] = field(default_factory=list)

    @property
    def finished(self) -> bool:
        return self.state == contract.RUN_FINISHED


def read_status(run_dir: Path) -> RunStatus | None:
    """The folder's run.json, or None when it has none; StateFileError for one that is not a
    run status (it is written atomically and durably: only a damaged or foreign file is that).
    Fields this code does not know (a newer writer's) are left out, not refused: the report
    reads archived runs of many commits."""
    path = run_dir / contract.RUN_FILE
    if not path.exists():
        return None
    doc = read_json(path, "a run status", ("state", "commit"))  # StateFileError
    known = {f.name for f in fields(RunStatus)}
    return RunStatus(**{k: v for k, v in doc.items() if k in known})  # (both required fields there)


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
    included) and seed: the CPU, the kernels torch runs on it (`dpa_runtime.float_kernels`),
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
