"""The sim's progress file: where a run is (SimSession.progress), for a sim that restarts.

Written after every batch through a temporary file and a rename, so a killed sim leaves the
old or the new version, never half of one. No fsync: it guards against a process that dies,
not a machine that loses power, and it is written tens of times a second.
"""

from __future__ import annotations

import json
from pathlib import Path

from dpa_runtime.atomic_file import write_atomic


class ProgressFileError(ValueError):
    """A progress file that cannot be used; the message says which and why."""


def write_progress(path: Path, progress: dict) -> None:
    text = json.dumps(progress).encode()
    write_atomic(path, lambda f: f.write(text), durable=False)


def read_progress(path: Path) -> dict | None:
    """The progress in `path`, None when there is none yet; ProgressFileError when broken."""
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as err:
        raise ProgressFileError(f"{path}: unreadable progress file ({err})") from err
    keys = {"env_steps", "step_id", "task", "block", "next_switch"}
    # one written before the sim kept its block lacks it (SimSession.resume_progress finds it)
    if not isinstance(doc, dict) or set(doc) not in (keys, keys - {"block"}):
        raise ProgressFileError(f"{path}: a progress file holds exactly {sorted(keys)}")
    return doc
