"""What `dpa train` checks of its output folder before it starts: no torch, no MuJoCo model.

A folder that holds another experiment's run is refused (nothing is overwritten), a resume of
a folder without a run is refused, and a resume of a finished run has nothing to do. The
command line runs these checks before it imports the learner, so a refusal takes a second,
not the several that importing torch takes; `train_in_process` runs the same checks.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from dpa_learner.config import LearnerConfig
from dpa_msgs_py import contract
from dpa_msgs_py.params import as_before, to_flat
from dpa_runtime.run_status import FINISHED, RunStatus, read_status
from dpa_runtime.state_file import RESTORE_OR_START_AFRESH, StateFileError, read_json
from dpa_sim.config import SimConfig


class RunRefused(ValueError):
    """An output folder or a resume that `dpa train` will not take; the message says why."""


def config_doc(sim_cfg: SimConfig, learner_cfg: LearnerConfig) -> dict:
    """config.json: the run's flat configs, as JSON gives them back."""
    doc = {contract.SIM_NODE.name: to_flat(sim_cfg), contract.LEARNER_NODE.name: to_flat(learner_cfg)}
    return json.loads(json.dumps(doc))


def behaved_as(stored: dict) -> dict:
    """A run's config.json with every option its code did not have yet at what that code did:
    an option's `before` value where it has one (`params.option`), else its default."""
    filled = config_doc(SimConfig(), LearnerConfig())
    before = {
        contract.SIM_NODE.name: as_before(SimConfig),
        contract.LEARNER_NODE.name: as_before(LearnerConfig),
    }
    for section, values in filled.items():
        values.update(before[section])
        values.update(stored.get(section, {}))
    return filled


def differences(stored: dict, current: dict) -> list[str]:
    """The settings in which a run's config.json and this run's configs differ. An option the
    stored run did not have yet (newer code) counts only if it is not at what the old code did
    (`behaved_as`)."""
    old_run = behaved_as(stored)
    out = []
    for section, values in current.items():
        old = old_run.get(section, {})
        for key, value in values.items():
            expected = old.get(key)
            if value != expected:
                out.append(f"{section}.{key}: {expected!r} there, {value!r} here")
    return out


def check_out(out: Path, doc: dict, resume: bool) -> RunStatus | None:
    """The status of the run in `out` (None: none yet), after refusing (RunRefused) a folder
    that holds another experiment's run, a resume of a folder that holds no run, and a folder
    whose run.json or config.json cannot be read (nothing there is touched)."""
    config_file = out / contract.CONFIG_FILE
    try:
        status = read_status(out)
        stored = None
        if status is not None and config_file.exists():
            stored = read_json(config_file, "a run configuration")
    except StateFileError as err:
        raise RunRefused(f"{err}: {RESTORE_OR_START_AFRESH}") from None
    if stored is not None:
        found = differences(stored, doc)
        if found:
            listed = "; ".join(found[:3])
            raise RunRefused(f"{out} holds a run of another experiment ({listed}); choose another --out")
    if resume and status is None:
        raise RunRefused(f"{out} holds no run to resume (no {contract.RUN_FILE})")
    return status


def nothing_to_do(out: Path, sim_cfg: SimConfig, learner_cfg: LearnerConfig, resume: bool) -> int | None:
    """The exit code of a `dpa train` that stops at its folder checks, saying why on stderr:
    2 refused, 0 a resume of a finished run; None when the run is to start or go on."""
    try:
        status = check_out(out, config_doc(sim_cfg, learner_cfg), resume)
    except RunRefused as err:
        print(f"dpa train: {err}", file=sys.stderr)
        return 2
    if resume and status is not None and status.state == FINISHED:
        print(
            f"dpa train: {out} is finished ({status.env_steps} env-steps); nothing to resume", file=sys.stderr
        )
        return 0
    return None
