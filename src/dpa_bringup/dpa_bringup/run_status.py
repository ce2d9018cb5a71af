"""Writing run.json (the record and its reader: dpa_msgs_py.run_status), so a sweep can skip
what is finished.

Written atomically when a run starts ("running") and when it ends ("finished"), with the
commit of the code that ran it (the report's protocol names it) and its env-steps.
"""

from __future__ import annotations

import json
import subprocess
import time
from dataclasses import asdict
from pathlib import Path

from dpa_learner.atomic_file import write_atomic
from dpa_msgs_py import contract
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


def write_status(run_dir: Path, status: RunStatus) -> None:
    status.updated = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    text = json.dumps(asdict(status), indent=2) + "\n"
    write_atomic(run_dir / contract.RUN_FILE, lambda f: f.write(text.encode()))
