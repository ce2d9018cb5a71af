"""DynamicsResidualDetector on short real RobotBatch streams (random actions).

The streams are kept short for test time, so the detector runs a scaled-down config
(smaller net, shorter warm-up); the stream is real MuJoCo: vanilla -> BigLeg -> vanilla ->
LongLegs, a new body, a return to a known one, and a third body.
"""

import copy
import dataclasses
import io
import math
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from dpa_detector.change_detector import FALSE_ALARM, KNOWN_TASK, NEW_TASK, AlarmDecision
from dpa_detector.config import DetectorConfig, DynamicsDetectorConfig, dynamics_options
from dpa_detector.detection_session import DetectionSession, load_checkpoint, save_checkpoint
from dpa_detector.dynamics_detector import DynamicsResidualDetector
from dpa_runtime.state_file import StateFileError
from dpa_sim.morphology import resolve_morphologies
from dpa_sim.robot_batch import RobotBatch

MORPHOLOGY_FILE = Path(__file__).resolve().parents[3] / "config" / "morphologies.yaml"
BODIES = resolve_morphologies(["vanilla", "bigleg", "longlegs"], str(MORPHOLOGY_FILE))
NUM_ENVS = 16
FIRST = 24_000  # env-steps on the first task: warm-up + calibration + 4k of testing
SEGMENT = 28_000  # on the second: detection, warm-up, calibration and some testing
RETURN = 14_000  # back on the first: detection, re-calibration and some testing
TAIL = 8_000  # on a third body, after the last switch
DELAY_GOAL = 5_000


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    """As the nodes run it: two threads on two busy cores mostly wait for each other."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def small_config(**changes) -> DynamicsDetectorConfig:
    """Scaled down to the short streams (the defaults warm up for 48k env-steps)."""
    config = DynamicsDetectorConfig(
        hidden_size=64,
        warmup_steps=16_000,
        warmup_train_every=4,
        calibration_steps=4_096,
        confirm_steps=1_024,
    )
    return dataclasses.replace(config, **changes)


def record(tasks_and_steps, seed):
    """The batches of a random-action stream that runs each (task, env-steps) in turn."""
    rng = np.random.default_rng(seed)
    sim = RobotBatch(BODIES[tasks_and_steps[0][0]], num_envs=NUM_ENVS, seed=seed)
    batch, _ = sim.reset()
    batches, switches = [batch], []
    end = 0
    for i, (_, steps) in enumerate(tasks_and_steps):
        end += steps
        while sim.env_steps < end:
            last = sim.env_steps + NUM_ENVS >= end and i + 1 < len(tasks_and_steps)
            switch_to = BODIES[tasks_and_steps[i + 1][0]] if last else None
            batch, _ = sim.step(rng.uniform(-1, 1, (NUM_ENVS, 6)), switch_to=switch_to)
            batches.append(batch)
            if last:
                switches.append(batch.env_steps)
    return batches, switches


def run(detector, batches):
    return [change for batch in batches for change in detector.observe(batch)]


@pytest.fixture(scope="module")
def switching(slow):
    """vanilla -> bigleg -> vanilla -> longlegs, what the detector made of it, and the detector
    just before the first switch."""
    stream = [("vanilla", FIRST), ("bigleg", SEGMENT), ("vanilla", RETURN), ("longlegs", TAIL)]
    batches, switches = record(stream, seed=3)
    detector = DynamicsResidualDetector(small_config())
    first_switch = next(i for i, b in enumerate(batches) if b.env_steps == switches[0])
    changes = run(detector, batches[:first_switch])
    before_switch = copy.deepcopy(detector)
    assert detector.pop_decisions() == []  # (no alarm before the first switch)
    for batch in batches[first_switch:]:
        changes += detector.observe(batch)
        DECISIONS.extend(detector.pop_decisions())
    return batches, switches, changes, before_switch


DECISIONS: list[AlarmDecision] = []  # the switching stream's decisions after an alarm


def test_fires_after_each_switch_within_the_delay_goal(switching):
    _, switches, changes, _ = switching
    assert len(changes) == len(switches) == 3, changes
    for change, switch in zip(changes, switches):
        assert 0 <= change.env_steps - switch <= DELAY_GOAL, (change, switch)
        assert change.method == "dynamics"
        assert change.score > change.threshold


def test_labels_a_new_task_recognises_the_first_one_again_and_labels_a_third_body_anew(switching):
    _, _, changes, _ = switching
    assert [(c.from_task, c.to_task) for c in changes] == [
        ("task_0", "task_1"),
        ("task_1", "task_0"),
        ("task_0", "task_2"),  # longer legs than vanilla's: not taken for either known body
    ]


def test_the_decisions_keep_the_misfits_of_the_batches_before_the_change(switching):
    """At the return to vanilla, vanilla's model misfits the batches taken just before the
    change (bigleg's) far more than the window after it: the evidence `drop_z` reads."""
    _, _, changes, _ = switching
    assert len(DECISIONS) == len(changes)  # no false alarm: each decision was a change
    assert [(d.task, d.to_task, d.outcome) for d in DECISIONS] == [
        (c.from_task, c.to_task, KNOWN_TASK if c.to_task == "task_0" else NEW_TASK) for c in changes
    ]
    assert [(d.env_steps, d.step_id, d.score) for d in DECISIONS] == [
        (c.env_steps, c.step_id, c.score) for c in changes
    ]
    after, before = DECISIONS[1].misfits, DECISIONS[1].misfits_before  # the return: from task_1 (bigleg)
    assert before["task_0"] - after["task_0"] > small_config().drop_z
    assert f"task_0={after['task_0']:.2f}" in DECISIONS[1].describe()
    # The body just left fits the window worse, though by less than rise_z here (random
    # actions): vanilla's model taking the window is what makes it a change.
    assert after["task_1"] > before["task_1"]


@pytest.mark.parametrize(
    ("fits", "fits_before", "takes"),
    [
        # A's stream, seed 5, plain PPO, the first return to vanilla (task_0; task_1 is bigleg)
        ({"task_0": 3.43, "task_1": 1.68}, {"task_0": 13.09, "task_1": -1.15}, True),
        ({"task_0": 3.43, "task_1": 1.68}, {}, False),  # nothing before to compare with
        ({"task_0": 3.43, "task_1": 1.68}, {"task_0": 5.0, "task_1": -1.15}, False),  # no drop
        ({"task_0": 6.0, "task_1": 1.68}, {"task_0": 13.09, "task_1": -1.15}, False),  # > match_z
        ({"task_0": 1.0, "task_1": 1.68}, {}, True),  # fits better than the current one
    ],
)
def test_a_stale_model_takes_a_window_it_fits_far_better_than_the_body_just_left(fits, fits_before, takes):
    outcome, to_task = DynamicsResidualDetector(small_config()).judge("task_1", fits, fits_before)
    assert (outcome == KNOWN_TASK and to_task == "task_0") is takes


@pytest.mark.parametrize(
    ("fits", "before", "strict", "as_in_e_runs"),
    [
        # E's seed 3 at 2,961,664 env-steps, vanilla throughout (task_0): bigleg's model dropped
        # from the running states to the new episodes' first ones, vanilla's hardly rose
        ({"task_0": 1.27, "task_1": 2.12}, {"task_0": -0.03, "task_1": 8.46}, False, True),
        ({"task_0": 1.27, "task_1": 0.9}, {"task_0": -0.03, "task_1": 1.0}, False, True),  # better, no drop
        ({"task_0": 1.27, "task_1": 0.9}, {"task_0": -0.03, "task_1": 8.46}, True, True),  # both
    ],
)
def test_while_the_current_model_explains_the_window_another_takes_it_only_by_both_signs(
    fits, before, strict, as_in_e_runs
):
    """The current model (task_0) fits the window about as it fitted the batches before the
    alarm. With strict_takeover another model (task_1) takes it only when it fits it better
    and has dropped by drop_z; without (the default, E's runs) either is enough."""
    for on, takes in ((True, strict), (False, as_in_e_runs)):
        judged = DynamicsResidualDetector(small_config(strict_takeover=on)).judge("task_0", fits, before)
        assert judged == ((KNOWN_TASK, "task_1") if takes else (FALSE_ALARM, "task_0"))


@pytest.mark.parametrize(
    ("fit", "fit_before", "unchanged"),
    [
        (1.06, 1.21, True),  # A's stream, seed 5, plain PPO, inside a bigleg block: drift
        (1.77, 1.28, True),  # the same with kl-0.2, inside a vanilla block
        (1.19, -0.20, True),  # kl-0.2, inside a bigleg block: the largest rise of a false alarm
        (1.68, -1.15, False),  # plain PPO's first return to vanilla: bigleg's model, a change
        (1.06, None, False),  # nothing before to compare with: veto_z alone decides
        (0.52, None, True),  # below veto_z
    ],
)
def test_a_model_that_fits_the_window_as_it_fitted_the_batches_before_saw_no_change(
    fit, fit_before, unchanged
):
    before = {} if fit_before is None else {"task_1": fit_before}
    outcome, _ = DynamicsResidualDetector(small_config()).judge("task_1", {"task_1": fit}, before)
    assert outcome == (FALSE_ALARM if unchanged else NEW_TASK)


@pytest.mark.usefixtures("switching")  # (it fills DECISIONS)
def test_every_decision_of_the_stream_comes_again_from_its_logged_misfits():
    """`judge` on an alarm's logged evidence gives the outcome the detector took (as
    scripts/redecide_alarms.py does for a run's alarms.jsonl)."""
    detector = DynamicsResidualDetector(small_config())
    assert DECISIONS
    for d in DECISIONS:
        outcome, to_task = detector.judge(d.task, d.misfits, d.misfits_before)
        assert outcome == d.outcome and (to_task == d.to_task or outcome == NEW_TASK), d


def test_a_stream_without_a_switch_gives_no_event(switching):
    # The same seed and actions without the switch: up to it, the stream is the one above,
    # so the detector picks up from its state there instead of warming up again.
    _, switches, _, before_switch = switching
    batches, _ = record([("vanilla", FIRST + 20_000)], seed=3)
    first_switch = next(i for i, b in enumerate(batches) if b.env_steps == switches[0])
    detector = copy.deepcopy(before_switch)
    assert detector.phase == "test" and detector.task == "task_0"
    assert run(detector, batches[first_switch:]) == []
    assert detector.phase == "test" and detector.task == "task_0"
    assert detector.pop_decisions() == []
    # A hair-trigger CUSUM fires on the same body: each alarm is weighed and dropped, and says why.
    jumpy = copy.deepcopy(before_switch)
    for test in jumpy._tests:
        test.k, test.h = 0.0, 0.5
    assert run(jumpy, batches[first_switch:]) == [] and jumpy.task == "task_0"
    decisions = jumpy.pop_decisions()
    assert decisions and all(d.outcome == FALSE_ALARM and d.to_task == d.task == "task_0" for d in decisions)
    assert all(d.misfits["task_0"] < small_config().veto_z for d in decisions)
    assert "nothing (a false alarm)" in decisions[0].describe()


def tiny_config(**changes) -> DynamicsDetectorConfig:
    """Far too small to detect well; enough to run every phase quickly. Its model fits the
    batches before a switch hardly better than after it, so `rise_z` is off: the tests that
    use it need an alarm that becomes a change."""
    config = DynamicsDetectorConfig(
        rise_z=-math.inf,
        hidden_size=16,
        train_batch=64,
        buffer_size=4_096,
        warmup_steps=2_048,
        calibration_steps=512,
        block_batches=2,
        confirm_steps=256,
        cusum_h=3.0,
    )
    return dataclasses.replace(config, **changes)


def trace(detector, batches):
    """What the detector did on every batch: its events, phase, label and test statistic."""
    return [(detector.observe(b), detector.phase, detector.task, detector.statistic) for b in batches]


def test_the_same_stream_and_seed_give_the_same_decisions(switching):
    batches, *_ = switching
    part = batches[1_300:1_900]  # around the first switch
    first = trace(DynamicsResidualDetector(tiny_config()), part)
    assert {phase for _, phase, _, _ in first} >= {"warmup", "calibrate", "test"}
    assert any(statistic > 0 for *_, statistic in first)
    assert trace(DynamicsResidualDetector(tiny_config()), part) == first
    assert trace(DynamicsResidualDetector(tiny_config(seed=1)), part) != first


def restored(detector: DynamicsResidualDetector) -> DynamicsResidualDetector:
    """A fresh detector loaded from `detector`'s state, through a file as a run checkpoint."""
    buffer = io.BytesIO()
    torch.save(detector.state_dict(), buffer)
    buffer.seek(0)
    fresh = DynamicsResidualDetector(detector.config)
    fresh.load_state_dict(torch.load(buffer, weights_only=True))
    return fresh


def test_a_detector_restored_from_its_state_takes_the_same_decisions(switching):
    """Checkpointed and restored into a fresh detector every 29 batches and whenever it starts
    to confirm an alarm, it gives the trace of a detector that never stopped."""
    batches, *_ = switching
    part = batches[1_300:2_300]  # around the first switch: every phase, an alarm, a new task
    config = tiny_config()
    whole = trace(DynamicsResidualDetector(config), part)
    assert {phase for _, phase, _, _ in whole} == {"warmup", "calibrate", "test", "confirm"}
    assert any(events for events, *_ in whole)
    detector, cut, was = DynamicsResidualDetector(config), [], "warmup"
    for k, batch in enumerate(part):
        cut.append((detector.observe(batch), detector.phase, detector.task, detector.statistic))
        if k % 29 == 0 or (detector.phase == "confirm") != (was == "confirm"):
            detector = restored(detector)
        was = detector.phase
    assert cut == whole


class RunsCode:
    """A pickle that would run a command when loaded (torch.load must refuse it)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_a_session_checkpoint_goes_on_where_it_was_and_a_bad_file_is_refused(switching, tmp_path):
    """detector_node's checkpoint: the dynamics detector goes on as if never stopped (the
    reward detector starts afresh); a file it cannot use is refused, saying why, unexecuted."""
    batches = switching[0][1_300:2_300]  # around the first switch: an alarm and a new task
    config = DetectorConfig(methods=["dynamics", "reward"], dynamics=tiny_config())

    def dynamics_changes(session, part):
        return [c for b in part for c in session.observe(b)[0] if c.method == "dynamics"]

    whole = DetectionSession(config)
    expected = dynamics_changes(whole, batches)
    assert expected
    first = DetectionSession(config)
    changes = dynamics_changes(first, batches[:150])  # before the switch (batch 200 here)
    path = tmp_path / "detector_checkpoint.pt"
    save_checkpoint(first, path)
    resumed = load_checkpoint(config, path).value
    assert resumed.counters.batches == 150 and resumed.tasks()["dynamics"] == first.tasks()["dynamics"]
    assert not changes and dynamics_changes(resumed, batches[150:]) == expected  # found after the restore
    assert resumed.counters.batches == whole.counters.batches
    assert load_checkpoint(config, tmp_path / "none.pt") is None

    other = dataclasses.replace(config, methods=["dynamics"])
    with pytest.raises(StateFileError, match="does not fit this run .it holds the methods"):
        load_checkpoint(other, path)
    path.write_bytes(path.read_bytes()[:1000])  # cut short, as by a full disk
    with pytest.raises(StateFileError, match="is not a detector checkpoint: a torch file cut short"):
        load_checkpoint(config, path)
    marker = tmp_path / "ran"
    torch.save(RunsCode(marker), path)
    with pytest.raises(StateFileError, match="is not a detector checkpoint: it holds more than tensors"):
        load_checkpoint(config, path)
    assert not marker.exists()


def test_survives_a_change_of_num_envs_a_reset_and_a_step_gap(switching):
    batches, *_ = switching
    detector = DynamicsResidualDetector(tiny_config())
    run(detector, batches[:300])
    rng = np.random.default_rng(0)
    sim = RobotBatch(BODIES["vanilla"], num_envs=3, seed=9)
    batch, _ = sim.reset()
    odd = [batch]
    for _ in range(50):
        batch, _ = sim.step(rng.uniform(-1, 1, (3, 6)))
        odd.append(batch)
    odd[20] = dataclasses.replace(odd[20], step_id=odd[20].step_id + 7)  # a lost message
    reset, _ = sim.reset()
    odd.append(reset)
    for batch in odd:
        assert detector.observe(batch) == []
    # Back to the 16-env stream (after a step id gap): it carries on to testing.
    run(detector, batches[300:600])
    assert detector.phase == "test"
    assert detector.model is not None and detector.model.obs_dim == 17


def test_rows_with_nan_are_skipped(switching):
    """Through warm-up, calibration and into testing with one env's transition broken in every
    third batch (and a whole batch of NaN): the model learns from the other rows and stays finite."""
    batches, *_ = switching
    detector = DynamicsResidualDetector(tiny_config())
    poisoned = []
    for k, batch in enumerate(batches[:300]):
        final_obs = batch.final_obs.copy()
        if k == 2:
            final_obs[:] = np.nan
        elif k % 3 == 0:
            final_obs[k % NUM_ENVS] = np.nan
        poisoned.append(dataclasses.replace(batch, final_obs=final_obs))
    assert run(detector, poisoned) == []
    assert detector.phase == "test" and np.isfinite(detector.statistic)
    assert all(torch.isfinite(p).all() for p in detector.model.net.parameters())


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("hidden_size", 0, "hidden_size must be > 0"),
        ("learning_rate", -1e-3, "learning_rate must be > 0"),
        ("cusum_k", -0.5, "cusum_k must be >= 0"),
        ("cusum_h", float("nan"), "cusum_h must be > 0"),
        ("match_z", float("inf"), "match_z must be finite"),
        ("buffer_size", 100, "buffer_size .* at least one train_batch"),
        ("block_batches", 0, "block_batches must be > 0"),
        ("env_trim", 0.5, r"env_trim must be in \[0, 0.5\)"),
        ("holdout_every", 1, "holdout_every must be >= 2"),
        ("max_tasks", 1, "max_tasks must be >= 2"),
        ("score_obs", [""], "score_obs must be observation names"),
    ],
)
def test_bad_config_values_are_refused(field, value, message):
    config = dataclasses.replace(DynamicsDetectorConfig(), **{field: value})
    with pytest.raises(ValueError, match=message):
        config.validate()
    with pytest.raises(ValueError, match=message):
        DynamicsResidualDetector(config)


def test_default_config_is_valid():
    DynamicsDetectorConfig().validate()


def test_command_line_options_start_from_their_base_and_are_validated():
    base = DynamicsDetectorConfig(hidden_size=64)
    options = dynamics_options(["rise_z=-.inf", "strict_takeover=true"], base=base)
    assert options.rise_z == -math.inf and options.strict_takeover is True
    assert options.hidden_size == 64 and base.rise_z != -math.inf
    with pytest.raises(ValueError, match="hidden_size must be > 0"):
        dynamics_options(["hidden_size=0"])
