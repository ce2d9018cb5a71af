"""A sweep's finished runs, kept small enough to live in the repository.

A run folder holds checkpoints, anchors and TensorBoard files, and stays outside the repo; a
machine that is replaced takes it along. The report needs a few kilobytes of each run:
config.json, run.json, eval.jsonl, task_changes.jsonl and two numbers of metrics.jsonl (the
training flip share, the warm starts), which `TRAINING_FILE` holds instead of that file's
megabytes. `archive_sweep` copies them into ARCHIVE/<setting>/seed-<n>/, with the trial's
experiment file that the sweep wrote beside it (<setting>/seed-<n>.yaml, what reruns that
cell): the layout of a sweep folder, so that `dpa report` reads an archive as it reads a
sweep, and runs made on several machines can be gathered into one.

A run already in the archive is compared, never overwritten: the same (setting, seed) must
give the same numbers (every evaluation, task change and training summary). A run that does
not is reported and left out, the archived one kept.

A finished run's files are whole: a log cut short, an empty eval.jsonl of a run that
evaluated, or a JSON file that is not what it should be is a `StateFileError` (or, for a
log's line, a `RecordLogError`) that names the file, never a number quietly left out.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import yaml

from dpa_msgs_py import contract
from dpa_msgs_py.record_log import RecordLogError, read_evaluations, read_metrics, read_task_changes
from dpa_msgs_py.records import EvalResult, TaskChange, UpdateStats
from dpa_runtime.run_status import RunStatus, read_status
from dpa_runtime.state_file import StateFileError, read_json

TRAINING_FILE = "training.json"  # the archive's summary of metrics.jsonl
RUN_SECTIONS = (contract.SIM_NODE.name, contract.LEARNER_NODE.name)  # of config.json
# A run folder's files that the archive copies as they are (those it has: alarms.jsonl is a
# detector-following run's, policy.safetensors, the final policy in tens of kB, that of a run
# that finished after runs began to save it: `dpa watch ARCHIVE/<setting>/seed-<n>` plays it).
COPIED_FILES = (
    contract.CONFIG_FILE,
    contract.RUN_FILE,
    contract.EVAL_FILE,
    contract.TASK_CHANGES_FILE,
    contract.ALARMS_FILE,
    contract.POLICY_FILE,
)
# What a rerun of the same (setting, seed) must give byte for byte; not run.json (its wall
# time, commit and time stamps), nor config.json (the same trial file gives the same one), nor
# alarms.jsonl (the evidence behind task_changes.jsonl; runs archived before it have none).
NUMBER_FILES = (contract.EVAL_FILE, contract.TASK_CHANGES_FILE, TRAINING_FILE)


class ArchiveError(ValueError):
    """An archive that cannot be written (a folder that is not a sweep's, an unwritable path)."""


@dataclass
class TrainingSummary:
    """What the report reads of a run's metrics.jsonl."""

    updates: int
    env_steps: int
    train_flip_share: float | None  # the mean over updates of the share of env-steps flipped
    warm_starts: int  # rollouts dropped for flipping, the policy restored


def summarise_training(rows: Sequence[UpdateStats]) -> TrainingSummary:
    rates = [row.flip_rate for row in rows]
    return TrainingSummary(
        len(rows),
        max((row.env_steps for row in rows), default=0),
        float(np.mean(rates)) if rates else None,
        sum(bool(row.warm_started) for row in rows),
    )


def read_training(run: Path) -> TrainingSummary:
    """An archived run's TRAINING_FILE, or a run folder's metrics.jsonl summarised."""
    archived = run / TRAINING_FILE
    if archived.exists():
        names = [f.name for f in dataclasses.fields(TrainingSummary)]
        doc = read_json(archived, "a training summary", names)
        return TrainingSummary(**{k: doc[k] for k in names})
    return summarise_training(read_metrics(run / contract.METRICS_FILE))


def read_config(run: Path) -> dict:
    """A run's config.json; StateFileError when it is not a run's configuration."""
    return read_json(run / contract.CONFIG_FILE, "a run configuration", RUN_SECTIONS)


def _whole(log: Path) -> Path:
    """`log`, after checking that its last line ends: a finished run's logs are whole, and a
    reader of a running one's would leave a line cut short out without a word."""
    if log.exists() and not log.read_bytes().endswith(b"\n") and log.stat().st_size:
        raise StateFileError(log, "is cut short: its last line has no end (truncated?)")
    return log


def finished_evaluations(run: Path, config: dict) -> list[EvalResult]:
    """A finished run's eval.jsonl, whole; StateFileError for one cut short, or empty where
    the run evaluated."""
    path = _whole(run / contract.EVAL_FILE)
    evaluations = read_evaluations(path)
    every = config[contract.LEARNER_NODE.name].get("eval_every", 0)
    if not evaluations and every:
        raise StateFileError(path, f"holds no evaluation, but the run evaluated every {every} env-steps")
    return evaluations


def finished_task_changes(run: Path) -> list[TaskChange]:
    """A finished run's task_changes.jsonl, whole (none when it has none)."""
    return read_task_changes(_whole(run / contract.TASK_CHANGES_FILE))


def run_status(run: Path) -> RunStatus | None:
    """A run folder's run.json (None: it has none); StateFileError for one that is not a run
    status: it is written atomically, so only a damaged or hand-edited file is that."""
    return read_status(run)


def finished(run: Path) -> bool:
    """Whether a run folder's run.json says it finished."""
    status = run_status(run)
    return status is not None and status.finished


def morphology_copy(run: Path, config: dict) -> dict[str, bytes]:
    """The morphology file the run's sim read its bodies from, by the name the archive keeps
    it under (none when it read none). Its path in config.json names the machine that ran the
    run, where the file may change or go; the copy makes the cell's bodies the archive's own
    (`dpa watch`, the report's figures and `dpa recheck` read it). StateFileError when the
    file is gone already."""
    named = config[contract.SIM_NODE.name].get("morphology_file", "")
    if not named:
        return {}
    path = Path(named)
    if not path.is_file():
        why = f"is gone: {run}'s sim read its bodies from it (archive the run where it ran)"
        raise StateFileError(path, why)
    return {contract.MORPHOLOGY_COPY_FILE: path.read_bytes()}


def archived_files(run: Path) -> dict[str, bytes]:
    """The files of a finished run that its archive holds, by name. StateFileError or
    RecordLogError when one cannot be read: refused here, not found later by the report."""
    files = {name: (run / name).read_bytes() for name in COPIED_FILES if (run / name).exists()}
    config = read_config(run)
    files.update(morphology_copy(run, config))
    finished_evaluations(run, config)
    finished_task_changes(run)
    summary = read_training(run)
    files[TRAINING_FILE] = (json.dumps(asdict(summary), indent=2) + "\n").encode()
    return files


@dataclass
class ArchiveOutcome:
    """The runs of one `archive_sweep`, as <setting>/seed-<n>."""

    added: list[str] = field(default_factory=list)
    same: list[str] = field(default_factory=list)  # already archived, with the same numbers
    completed: list[str] = field(default_factory=list)  # files a same run added to its archived copy
    differ: list[str] = field(default_factory=list)  # already archived with other numbers: left out
    unfinished: list[str] = field(default_factory=list)
    unreadable: list[str] = field(default_factory=list)  # finished, a file unreadable: left out, and why


def _content(path: Path) -> bytes | None:
    return path.read_bytes() if path.exists() else None


def repository_root(path: Path) -> Path | None:
    """The git checkout that `path` lies in (None outside one)."""
    for folder in (path.resolve(), *path.resolve().parents):
        if (folder / ".git").exists():
            return folder
    return None


def portable_trial_file(trial_file: Path, root: Path | None) -> bytes:
    """The trial file as the archive keeps it: an absolute morphology_file becomes a path
    relative to `root` (the archive's checkout), if `root` holds a file of the same bytes
    there. The sweep writes absolute paths (its trials run wherever Ray puts them), which
    name the machine that ran it; the archived file must rerun from any clone's root."""
    content = trial_file.read_bytes()
    try:
        sim = yaml.safe_load(content)[contract.SIM_NODE.name]["ros__parameters"]
        named = Path(sim["morphology_file"])
    except (yaml.YAMLError, KeyError, TypeError):
        return content
    if root is None or not named.is_absolute() or not named.is_file():
        return content
    for k in range(1, len(named.parts)):  # the longest tail of the path that the checkout holds
        tail = Path(*named.parts[k:])
        if (root / tail).is_file() and (root / tail).read_bytes() == named.read_bytes():
            return content.replace(str(named).encode(), str(tail).encode())
    return content


def _differing(files: dict[str, bytes], trial: bytes | None, archived: Path) -> list[str]:
    """The number files, and the trial's experiment file, in which a run and its archived
    copy differ. A run without a trial file (one `dpa train` run from the archived trial
    file, to check a cell) is compared on its numbers alone."""
    found = [name for name in NUMBER_FILES if files.get(name) != _content(archived / name)]
    if trial is not None and trial != _content(archived.with_suffix(".yaml")):
        found.append(archived.with_suffix(".yaml").name)
    return found


def _machines_note(run: Path, archived: Path) -> str:
    """The two runs' machines where they differ: a seed repeats its numbers only on its own
    kind, so other numbers from another machine are no sign of a change in the code."""
    try:
        ours, theirs = run_status(run).machines, run_status(archived).machines
    except (StateFileError, AttributeError) as err:  # AttributeError: the archived one has none
        return f"; the archived run's machines unknown ({err})"
    if ours == theirs:
        return ""
    return f"; ran on {ours or 'unrecorded machines'}, the archived run on {theirs or 'unrecorded machines'}"


def _replace(path: Path, content: bytes) -> None:
    """`path` holds `content` or what it held before, never a part (a crash mid-write)."""
    partial = path.with_name(f".{path.name}.partial")
    partial.write_bytes(content)
    partial.replace(path)


def _write_beside(files: dict[str, bytes], target: Path) -> None:
    """Written into a hidden folder beside `target`, then renamed: a crash leaves no
    half-archived run (and the report's seed-* glob does not see the hidden one)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}-", dir=target.parent))
    try:
        staging.chmod(0o755)  # mkdtemp's 0700 would hide the run from the archive's other readers
        for name, content in files.items():
            (staging / name).write_bytes(content)
        staging.rename(target)
    except OSError:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def archive_sweep(sweep: Path, archive: Path) -> ArchiveOutcome:
    """Copies the finished runs of the sweep folder `sweep` into `archive` (see the module)."""
    runs = sorted(p for p in sweep.glob("*/seed-*") if p.is_dir())
    if not runs:
        raise ArchiveError(f"{sweep} holds no run folder (<setting>/seed-<n>/): not a sweep's --out")
    outcome, root = ArchiveOutcome(), repository_root(archive)
    for run in runs:
        name = f"{run.parent.name}/{run.name}"
        try:
            if not finished(run):
                outcome.unfinished.append(name)
                continue
            files = archived_files(run)
        except (StateFileError, RecordLogError) as err:  # the other runs are still archived
            outcome.unreadable.append(f"{name} ({err})")
            continue
        target, trial_file = archive / name, run.with_suffix(".yaml")
        trial = portable_trial_file(trial_file, root) if trial_file.exists() else None
        if target.exists():
            if found := _differing(files, trial, target):
                outcome.differ.append(f"{name} ({', '.join(found)}{_machines_note(run, target)})")
            else:  # the same run again: what the archived copy lacks (its final policy) is added
                outcome.same.append(name)
                for file in sorted(set(files) - {p.name for p in target.iterdir()} - set(NUMBER_FILES)):
                    _replace(target / file, files[file])
                    outcome.completed.append(f"{name}/{file}")
            continue
        try:
            if trial is not None:  # before the run: an archived run always has its trial file
                target.parent.mkdir(parents=True, exist_ok=True)
                _replace(target.with_suffix(".yaml"), trial)
            _write_beside(files, target)
        except OSError as err:
            raise ArchiveError(f"cannot write {target}: {err}") from err
        outcome.added.append(name)
    return outcome
