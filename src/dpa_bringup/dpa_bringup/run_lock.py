"""One writer a run folder: `dpa train` and `dpa up` hold its lock while they run.

Without it, a second command on the same folder (a sweep started twice, a resume while a
killed sweep's trial still runs) starts over or goes on in it beside the first: the two
delete or interleave each other's logs and checkpoints. The lock is an flock on
`RUN_LOCK_FILE` in the folder: the kernel drops it with the process, however that ends
(SIGKILL too), so a run that crashed can always be resumed. The file holds the pid of its
holder, for the refusal to name. The file stays when the run ends (a process that opened it
just before a removal would lock a file nobody else sees), except in a folder the command
created and left empty, as a refused run does: that goes again, lock and all.
"""

from __future__ import annotations

import fcntl
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

RUN_LOCK_FILE = ".run.lock"


class RunInUse(RuntimeError):
    """Another process holds the run folder; the message names it."""


@contextmanager
def hold_run_folder(folder: Path) -> Iterator[None]:
    """Create `folder` if need be and hold its lock until the block ends; RunInUse at once
    (no waiting) when another process (or another block of this one) holds it."""
    created = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    lock = folder / RUN_LOCK_FILE
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)  # not inherited by the nodes it starts
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise RunInUse(
                f"{folder} is in use by another run (pid {holder}); wait for it to end, or stop it first"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
        if created and [p.name for p in folder.iterdir()] == [RUN_LOCK_FILE]:
            lock.unlink()
            folder.rmdir()
    finally:
        os.close(fd)  # drops the lock


def run_holding(folder: Path, program: str, run: Callable[[], int]) -> int:
    """`run()`'s exit code, run while holding `folder`'s lock; 2, with the reason on stderr,
    when another process holds it (nothing in the folder is touched)."""
    try:
        with hold_run_folder(folder):
            return run()
    except RunInUse as err:
        print(f"{program}: {err}", file=sys.stderr)
        return 2


def lock_holder(folder: Path) -> int | None:
    """The pid of the process holding `folder`'s lock, None when none does, read from the
    kernel's table of locks (/proc/locks), not from the pid the file holds: that one stays
    behind when its holder is killed. Taking the lock to find out is not an option: a run
    starting in that instant would be refused."""
    try:
        inode = (folder / RUN_LOCK_FILE).stat().st_ino
        table = Path("/proc/locks").read_text()
    except OSError:
        return None
    for line in table.splitlines():
        # "1: FLOCK  ADVISORY  WRITE 10733 fe:00:5483026 0 EOF"; a waiter's line has "->" second
        parts = line.split()
        if len(parts) >= 6 and parts[1] == "FLOCK" and parts[5].rsplit(":", 1)[-1] == str(inode):
            return int(parts[4])
    return None
