"""`dpa recheck`: rerun archived cells for their first env-steps and compare their evaluations.

The report promises that a (setting, seed) reruns to its numbers. Rerunning a whole cell takes
an hour; its first evaluations take a minute, and a run that is going to differ differs
there already (a changed rounding anywhere reaches every later number). So each cell's trial
file (ARCHIVE/<setting>/seed-<n>.yaml, what the sweep ran) runs as its own `dpa train`,
stopped after `steps` env-steps, and every evaluation it made before then must equal the
archived one in every field. The machine matters (`dpa_runtime.float_kernels`): each check
names the machines the archived run ran on beside this one, and is appended to the cell's
rechecks.jsonl (a `Recheck`), which the report counts.
"""

from __future__ import annotations

import dataclasses
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import yaml

from dpa_analysis.run_archive import finished_evaluations, read_config
from dpa_bringup.run_overrides import RunOverrides
from dpa_bringup.run_plan import override
from dpa_learner.config import LearnerConfig
from dpa_msgs_py import contract
from dpa_msgs_py.params import as_before, nest
from dpa_msgs_py.record_log import RecordLogError, append_record, read_evaluations
from dpa_msgs_py.records import EvalResult, Recheck
from dpa_runtime.run_status import read_status, source_commit
from dpa_runtime.state_file import StateFileError
from dpa_sim.config import SimConfig


class RecheckError(ValueError):
    """A cell that cannot be rechecked: no such cell, no trial file, an unreadable archive."""


@dataclass
class CellCheck:
    cell: str  # <setting>/seed-<n>
    archived_on: list[str]  # the archived run's machines (none recorded before 2026-12-18)
    result: Recheck  # what is appended to the cell's rechecks.jsonl

    @property
    def same(self) -> bool:
        return self.result.same

    def line(self) -> str:
        archived_on = "; ".join(self.archived_on) or "a machine not recorded"
        where = f"archived from {archived_on}, rerun on {'; '.join(self.result.machines)}"
        if self.same:
            return f"{self.cell}: the same numbers ({self.result.compared} evaluations); {where}"
        if not self.result.compared:
            return f"{self.cell}: no evaluation before the stop to compare; {where}"
        return f"{self.cell}: DIFFERENT numbers: {self.result.first_difference}; {where}"


def cells_of(archive: Path) -> list[str]:
    """Every archived cell with its trial file, as <setting>/seed-<n>."""
    return sorted(
        f"{trial.parent.name}/{trial.stem}"
        for trial in archive.glob("*/seed-*.yaml")
        if (trial.with_suffix("") / contract.EVAL_FILE).is_file()
    )


def _first_difference(archived: list[EvalResult], rerun: list[EvalResult]) -> str:
    for old, new in zip(archived, rerun, strict=False):
        if old != new:
            changed = [
                f.name for f in dataclasses.fields(old) if getattr(old, f.name) != getattr(new, f.name)
            ]
            return (
                f"evaluation {old.eval_index} of {old.task} at {old.env_steps} env-steps: "
                f"return {old.return_mean:.3f} archived, {new.return_mean:.3f} now ({', '.join(changed)})"
            )
    if len(rerun) < len(archived):
        return f"the rerun made {len(rerun)} evaluations before the stop, the archive {len(archived)}"
    return ""


def _as_it_ran(trial: Path, config: dict, scratch: Path) -> Path:
    """The trial file to rerun: `trial` itself, or a copy in `scratch` that sets each option
    the archived run's code did not have yet (absent from its config.json) to what that code did,
    not to today's default (`params.option`'s `before`), and reads the bodies from the cell's
    copy of its morphology file (the path the trial names is the machine's that ran it)."""
    missing = {
        node.name: nest({k: v for k, v in as_before(cls).items() if k not in config.get(node.name, {})})
        for node, cls in ((contract.SIM_NODE, SimConfig), (contract.LEARNER_NODE, LearnerConfig))
    }
    kept = trial.with_suffix("") / contract.MORPHOLOGY_COPY_FILE
    if kept.is_file():
        missing[contract.SIM_NODE.name]["morphology_file"] = str(kept.resolve())
    if not any(missing.values()):
        return trial
    doc = override(yaml.safe_load(trial.read_text()), RunOverrides(setting=missing))
    copy = scratch / f"{trial.parent.name}-{trial.name}"
    copy.write_text(yaml.safe_dump(doc, sort_keys=False))
    return copy


def recheck_cell(archive: Path, cell: str, steps: int, scratch: Path) -> CellCheck:
    """Run `cell`'s trial file for `steps` env-steps in `scratch` and compare its evaluations
    made before then with the archived ones."""
    trial, archived_run = archive / f"{cell}.yaml", archive / cell
    if not trial.is_file() or not (archived_run / contract.EVAL_FILE).is_file():
        raise RecheckError(f"{archive}: no cell {cell} (its trial file {trial.name} and its evaluations)")
    try:
        config = read_config(archived_run)
        steps = min(steps, config[contract.LEARNER_NODE.name]["total_env_steps"])  # at most all of it
        every = finished_evaluations(archived_run, config)
        archived_on = status.machines if (status := read_status(archived_run)) else []
    except (StateFileError, RecordLogError) as err:  # each names the file
        raise RecheckError(str(err)) from None
    except (KeyError, TypeError) as err:
        raise RecheckError(
            f"{archived_run / contract.CONFIG_FILE} is not a run configuration ({err})"
        ) from None
    whole = steps == config[contract.LEARNER_NODE.name]["total_env_steps"]

    def compared(e: EvalResult) -> bool:  # a shortened rerun's last one the archive made later, or never
        return whole or e.env_steps < steps

    archived = [e for e in every if compared(e)]
    out = scratch / cell.replace("/", "-")
    rerun_file = _as_it_ran(trial, config, scratch)
    command = ["dpa", "train", "--config", str(rerun_file), "--total-steps", str(steps), "--out", str(out)]
    done = subprocess.run([*command, "--quiet"], capture_output=True, text=True)
    if done.returncode != 0:
        raise RecheckError(f"{cell}: dpa train failed: {done.stderr.strip()[-800:]}")
    rerun = [e for e in read_evaluations(out / contract.EVAL_FILE) if compared(e)]
    rerun_on = status.machines if (status := read_status(out)) else []
    result = Recheck(steps, len(archived), _first_difference(archived, rerun), rerun_on, source_commit())
    append_record(archived_run / contract.RECHECKS_FILE, result)  # the evidence goes with the cell
    return CellCheck(cell, archived_on, result)


def recheck(archive: Path, cells: list[str], steps: int, on_check=lambda check: None) -> list[CellCheck]:
    """Every cell of `cells` (all the archive's when empty), one after another."""
    cells = cells or cells_of(archive)
    if not cells:
        raise RecheckError(f"{archive}: no archived cell with a trial file (<setting>/seed-<n>.yaml)")
    checks = []
    with tempfile.TemporaryDirectory(prefix="dpa-recheck-") as scratch:
        for cell in cells:
            checks.append(recheck_cell(archive, cell, steps, Path(scratch)))
            on_check(checks[-1])
    return checks
