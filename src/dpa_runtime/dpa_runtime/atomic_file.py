"""Files that are either wholly old or wholly new: checkpoints, indexes, logs rewritten, run.json."""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO


def write_atomic(
    path: Path, write: Callable[[BinaryIO], object], durable: bool = True, previous: Path | None = None
) -> None:
    """Write `path` through a temporary file in its folder: readers see old or new, never half.
    `durable` also syncs the file and its folder to disk, so the new version survives a machine
    that loses power; without it, only a process that dies mid-write is guarded against (for
    files written many times a second). With `previous`, the version `path` held is kept there
    (the new one is whole on disk before the old one moves), so a reader always finds the
    newest, the one before, or both.

    `write` writes into memory first: a file that cannot be written (no space left, a file-size
    limit) then fails here as an OSError naming `path` with its errno, not inside a library's
    writer as whatever that makes of a short write (torch: "unexpected pos")."""
    buffer = io.BytesIO()
    write(buffer)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            try:
                f.write(buffer.getbuffer())
                f.flush()
                if durable:
                    os.fsync(f.fileno())
            except OSError as err:
                raise OSError(err.errno, err.strerror, str(path)) from err
        if previous is not None and path.exists():
            os.replace(path, previous)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    if durable:  # the rename itself lives in the folder's entry
        folder = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(folder)
        finally:
            os.close(folder)


def keep_rows(path: str | Path, keep: Callable[[dict], bool]) -> int:
    """Rewrite a JSON-lines log (atomically) with only its whole rows that `keep` accepts; how
    many are left. A resumed run drops what it logged after its checkpoint, since it logs it again."""
    path = Path(path)
    if not path.exists():
        return 0
    raw = path.read_bytes()
    lines = raw[: raw.rfind(b"\n") + 1].decode("utf-8").splitlines()
    kept = [line for line in lines if keep(json.loads(line))]
    text = "".join(line + "\n" for line in kept).encode("utf-8")
    write_atomic(path, lambda f: f.write(text), durable=False)
    return len(kept)
