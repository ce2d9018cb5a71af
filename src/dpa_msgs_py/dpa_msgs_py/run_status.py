"""run.json, a run folder's state: its typed record and its reader.

`dpa train` and `dpa up` write it (dpa_bringup.run_status); sweeps read it to skip what is
finished, the archive and the report to take only finished runs.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from pathlib import Path

from dpa_msgs_py import contract


@dataclass
class RunStatus:
    state: str  # contract.RUN_RUNNING or contract.RUN_FINISHED
    commit: str  # `git describe --always --dirty` of the source tree, "" outside a checkout
    env_steps: int = 0
    total_env_steps: int = 0
    wall_s: float = 0.0
    resumes: int = 0  # times the run went on from its checkpoint
    updated: str = ""  # UTC time of this write
    # Every machine it ran on, in order (dpa_bringup.run_status.this_machine). A seed gives the
    # same numbers only on the same kind: another CPU's float kernels make another run.
    machines: list[str] = field(default_factory=list)

    @property
    def finished(self) -> bool:
        return self.state == contract.RUN_FINISHED


def read_status(run_dir: Path) -> RunStatus | None:
    """The folder's run.json, or None when it has none (or one that is not a run status).
    Fields this code does not know (a newer writer's) are left out, not refused: the report
    reads archived runs of many commits."""
    try:
        doc = json.loads((run_dir / contract.RUN_FILE).read_text())
        known = {f.name for f in fields(RunStatus)}
        return RunStatus(**{k: v for k, v in doc.items() if k in known})
    except (OSError, ValueError, TypeError, AttributeError):  # AttributeError: not an object
        return None
