"""The files a run goes on from: checkpoints, the sim's progress, the anchor index, run.json.

Every reader of such a file comes here, so that a damaged one ends the same way wherever it
is: its contents, or a `StateFileError`, one line that names the file and says what is wrong
with it in our own words. A library's message never reaches the user: torch's, for one,
advises loading with weights_only=False, which would run whatever the file holds. Torch files
are loaded with `weights_only=True` only: tensors and plain data, never code.

A writer that a run can fall back on keeps the version before beside the newest
(`previous_of`: checkpoint.pt and checkpoint.prev.pt), both replaced atomically (or, for a
file written before every batch, overwritten in place: `save_json_in_place`). `restore`
is how a run goes on: from the newest file, or from the previous one when the newest cannot
be used; the newest is then kept aside byte for byte (<name>.unreadable), so that the next
save does not push the good previous one out.
"""

from __future__ import annotations

import errno
import io
import json
import os
import warnings
import zipfile
from collections.abc import Callable, Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar

from dpa_runtime.atomic_file import write_atomic

S = TypeVar("S")
T = TypeVar("T")

# The advice of a run's own files; a file that has a cheaper way out says so itself.
RESTORE_OR_START_AFRESH = "restore it from a copy, or start afresh with a new --out"
UNREADABLE_SUFFIX = ".unreadable"
TORCH_ZIP_MAGIC = b"PK\x03\x04"  # torch.save writes a zip archive


class StateFileError(ValueError):
    """A file a run goes on from that cannot be used; `path` is the file and `reason` why,
    a clause that reads after the path ("is empty")."""

    def __init__(self, path: str | Path, reason: str) -> None:
        super().__init__(f"{path} {reason}")
        self.path = Path(path)
        self.reason = reason


def previous_of(path: Path) -> Path:
    """Where the version before `path` is kept: checkpoint.pt -> checkpoint.prev.pt."""
    return path.with_name(f"{path.stem}.prev{path.suffix}")


# --- writing ------------------------------------------------------------------------------


def save_torch(path: Path, state: dict, keep_previous: bool = True) -> None:
    """`torch.save` of tensors and plain data, atomically and durably; the version it replaces
    is kept as `previous_of(path)` (unless not `keep_previous`)."""
    import torch

    previous = previous_of(path) if keep_previous else None
    write_atomic(path, lambda f: torch.save(state, f), previous=previous)


def save_json(path: Path, doc: Any, keep_previous: bool = True) -> None:
    """`doc` as JSON, atomically and durably; the version it replaces kept as `previous_of(path)`."""
    text = json.dumps(doc, indent=2).encode()
    previous = previous_of(path) if keep_previous else None
    write_atomic(path, lambda f: f.write(text), previous=previous)


def save_json_in_place(path: Path, doc: Any) -> None:
    """`doc` as JSON over `path`'s bytes, after those bytes went over `previous_of(path)`: for
    a small file written many times a second, which a killed process must leave readable
    (the newest or the one before) but a machine that loses power need not.

    No temporary file and no rename, unlike save_json: on ext4 (auto_da_alloc, its default) a
    rename over a file starts the new data's write-back, milliseconds a write where a write in
    place takes microseconds (docs/notes/measurements.md). Each file takes one pwrite at
    offset 0, of under a page, padded with spaces (JSON's whitespace) to the file's length so
    that no tail of a longer text is left: a process killed mid-way leaves it done or not begun.
    On one line: json's C encoder does not indent.
    """
    text = json.dumps(doc).encode()
    try:
        newest = path.read_bytes()
    except FileNotFoundError:
        newest = b""
    if newest:
        _write_padded(previous_of(path), newest)
    _write_padded(path, text)


def _write_padded(path: Path, data: bytes) -> None:
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o644)
        try:
            padded = data.ljust(os.fstat(fd).st_size, b" ")
            if os.pwrite(fd, padded, 0) != len(padded):
                raise OSError(errno.EIO, "short write")
        finally:
            os.close(fd)
    except OSError as err:
        raise OSError(err.errno, err.strerror, str(path)) from err


# --- reading ------------------------------------------------------------------------------


def _read_bytes(path: Path) -> bytes:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise StateFileError(path, "is missing") from None
    except OSError as err:
        raise StateFileError(path, f"cannot be read ({err.strerror or type(err).__name__})") from None
    if not raw:
        raise StateFileError(path, "is empty (0 bytes)")
    return raw


def _looks_like_json(raw: bytes) -> bool:
    try:
        json.loads(raw)
    except ValueError:
        return False
    return True


def _looks_like_safetensors(raw: bytes) -> bool:
    """A little-endian header length, then that many bytes of JSON (a policy file's layout)."""
    size = int.from_bytes(raw[:8], "little")
    return len(raw) >= 8 + size and raw[8:9] == b"{" and _looks_like_json(raw[8 : 8 + size])


def _lacking(found: object, keys: Collection[str]) -> list[str]:
    if not isinstance(found, dict):
        return list(keys)
    return [k for k in keys if k not in found]


def _without(kind: str, found: object, keys: Collection[str]) -> str:
    """What a readable file holds instead of what was expected, as a clause."""
    if not isinstance(found, dict):
        return f"{kind} holding a {type(found).__name__}, not a dict"
    return f"{kind} without {', '.join(repr(k) for k in _lacking(found, keys))}"


def read_torch(path: Path, what: str, keys: Collection[str] = ()) -> dict:
    """The dict a torch file holds, with at least `keys`; StateFileError saying why not. `what`
    names the kind of file expected, with its article ("a run checkpoint")."""
    import torch

    raw = _read_bytes(path)
    try:
        with warnings.catch_warnings():  # torch's notes on pickle protocols are not the user's
            warnings.simplefilter("ignore")
            state = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception:  # a damaged or foreign file fails in many ways; all mean "not one"
        if zipfile.is_zipfile(io.BytesIO(raw)):  # whole, so its pickle holds more than data
            why = "it holds more than tensors and plain data (never loaded: it could run code)"
        elif raw.startswith(TORCH_ZIP_MAGIC):
            why = "a torch file cut short or damaged (truncated?)"
        elif _looks_like_json(raw):
            why = "a JSON file"
        elif _looks_like_safetensors(raw):
            why = "a safetensors file (a policy's weights?)"
        else:
            why = "not a torch file (damaged, or another kind of file?)"
        raise StateFileError(path, f"is not {what}: {why}") from None
    if _lacking(state, keys):
        raise StateFileError(path, f"is not {what}: {_without('a torch file', state, keys)}")
    return state


def read_json(path: Path, what: str, keys: Collection[str] = ()) -> dict:
    """The object a JSON file holds, with at least `keys`; StateFileError saying why not."""
    raw = _read_bytes(path)
    try:
        doc = json.loads(raw)
    except ValueError:  # undecodable bytes too (UnicodeDecodeError)
        raise StateFileError(path, f"is not {what}: not JSON (truncated or damaged?)") from None
    if _lacking(doc, keys):
        raise StateFileError(path, f"is not {what}: {_without('JSON', doc, keys)}")
    return doc


# Raised by code that puts a file's contents into objects made for this run, when they do not
# fit (another run's file: other shapes, other envs, other tasks).
MISFIT_ERRORS = (ValueError, KeyError, TypeError, RuntimeError, IndexError, AttributeError)


def does_not_fit(path: Path, err: Exception) -> StateFileError:
    """A file read whole whose contents do not fit this run, as one line. Our own ValueErrors
    say what differs; the others (torch's shape errors among them) are named, not quoted."""
    if isinstance(err, ValueError) and str(err):
        detail = str(err).splitlines()[0][:200]
    elif isinstance(err, KeyError):
        detail = f"it has no {err}"
    else:
        detail = f"{type(err).__name__}: other shapes or fields than this run's"
    return StateFileError(path, f"does not fit this run ({detail}; another run's file?)")


# --- going on from the newest file, or the one before ---------------------------------------


@dataclass(frozen=True)
class Restored(Generic[T]):
    value: T
    path: Path  # the file it came from
    newest_problem: StateFileError | None = None  # why the newest was passed over (None: it was used)
    kept_as: Path | None = None  # where that newest now lies, byte for byte

    def fallback_line(self, back: str) -> str:
        """The one line a fallback is told in; `back` says how far back it went."""
        kept = f"; the unusable file is kept as {self.kept_as.name}" if self.kept_as else ""
        return f"{self.newest_problem}; went back to {self.path.name} ({back}){kept}"


def restore(path: Path, read: Callable[[Path], S], apply: Callable[[S], T]) -> Restored[T] | None:
    """`apply(read(path))`, or the same of `previous_of(path)` when the newest is missing or
    cannot be used; None when neither file exists. `read` raises StateFileError for a file it
    cannot read; `apply` puts what it read into objects of this run, fresh each time (a newest
    that fails half-way must not leave its half behind) and raises one of MISFIT_ERRORS when
    it does not fit. StateFileError naming both files when neither can be used; a
    StateFileError that `apply` raises about another file (an anchor's) is passed on."""
    previous = previous_of(path)
    if not path.exists() and not previous.exists():
        return None
    try:
        return Restored(_use(path, read, apply), path)
    except StateFileError as err:
        if err.path != path:
            raise
        newest = err
    try:
        value = _use(previous, read, apply)
    except StateFileError as err:
        if err.path != previous:
            raise
        raise StateFileError(path, f"{newest.reason}, and {previous.name} {err.reason}") from None
    kept_as = None
    if path.exists():  # aside, so that the next save keeps the previous file
        kept_as = unused_path(path.with_name(path.name + UNREADABLE_SUFFIX))
        os.replace(path, kept_as)
    return Restored(value, previous, newest, kept_as)


def _use(path: Path, read: Callable[[Path], S], apply: Callable[[S], T]) -> T:
    state = read(path)
    try:
        return apply(state)
    except StateFileError:
        raise
    except MISFIT_ERRORS as err:
        raise does_not_fit(path, err) from None


def unused_path(path: Path) -> Path:
    """`path`, or `path`-1, -2, ... : the first name that nothing has yet (nothing overwritten)."""
    candidate, n = path, 1
    while candidate.exists():
        candidate, n = path.with_name(f"{path.name}-{n}"), n + 1
    return candidate
