"""run.json: what state a run folder is in, so a sweep can skip what is finished.

Written atomically when a run starts ("running") and when it ends ("finished"), with the
commit of the code that ran it (the report's protocol names it) and its env-steps.
"""

from __future__ import annotations

import json
import subprocess
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from dpa_learner.atomic_file import write_atomic
from dpa_msgs_py import contract

RUNNING, FINISHED = contract.RUN_RUNNING, contract.RUN_FINISHED


@dataclass
class RunStatus:
    state: str  # RUNNING or FINISHED
    commit: str  # `git describe --always --dirty` of the source tree, "" outside a checkout
    env_steps: int = 0
    total_env_steps: int = 0
    wall_s: float = 0.0
    resumes: int = 0  # times the run went on from its checkpoint
    updated: str = ""  # UTC time of this write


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


def read_status(run_dir: Path) -> RunStatus | None:
    """The folder's run.json, or None when it has none (or one that is not a run status)."""
    try:
        doc = json.loads((run_dir / contract.RUN_FILE).read_text())
        return RunStatus(**doc)
    except (OSError, ValueError, TypeError):
        return None


def write_status(run_dir: Path, status: RunStatus) -> None:
    status.updated = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    text = json.dumps(asdict(status), indent=2) + "\n"
    write_atomic(run_dir / contract.RUN_FILE, lambda f: f.write(text.encode()))
