"""detector_node for real: a process on its own domain, fed over DDS, its events read back."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np

from dpa_bringup.malformed_messages import still_batch
from dpa_bringup.node_process import isolated_env
from dpa_detector.config import DetectorConfig, DynamicsDetectorConfig
from dpa_detector.detection_session import DetectionSession, load_checkpoint, save_checkpoint
from dpa_msgs_py import contract
from dpa_msgs_py.batch_codec import decode_step, encode_step, encode_table
from dpa_msgs_py.event_codec import decode_events, flip_from_event, task_change_from_event
from dpa_msgs_py.records import StepBatch
from dpa_runtime.exit_codes import UNUSABLE_FILE

DETECTOR = "dpa_detector.detector_node"
WAIT = 30.0
# The first sign of a node just started: it imports torch and scikit-learn first, which takes
# several times longer on a loaded machine than on an idle one.
START_WAIT = 120.0


def detector_values(diags) -> dict[str, str]:
    for msg in reversed(list(diags)):
        for event in decode_events(msg):
            if event.name == "dpa_detector":
                return event.values
    return {}


def synthetic_batch(step_id: int, n: int, flipped_env: int | None, pitch: float) -> StepBatch:
    flipped = np.zeros(n, dtype=bool)
    pitches = np.zeros(n)
    if flipped_env is not None:
        flipped[flipped_env], pitches[flipped_env] = True, pitch
    return still_batch(step_id, n, flipped=flipped, pitch=pitches, action_names=())


def test_flips_are_reported_and_malformed_batches_are_skipped(start_node, client):
    start_node(
        DETECTOR,
        {
            "methods": ["reward"],
            "diagnostics_period_s": 0.2,
            "flip.confirm_steps": 3,
            "flip.recover_steps": 2,
        },
    )
    flips = client.collect(contract.FLIP, lambda m: [flip_from_event(e) for e in decode_events(m)])
    diags = client.collect(contract.DIAGNOSTICS)
    steps = client.publisher(contract.STEP)
    client.wait_for(lambda: steps.get_subscription_count() > 0, WAIT, "the detector to subscribe")
    for k in range(1, 9):  # env 1 on its back for steps 2..5, upright after
        msg = encode_step(synthetic_batch(k, 2, 1 if 2 <= k <= 5 else None, pitch=3.0))
        steps.publish(msg)
        client.wait_for(lambda k=k: detector_values(diags).get("batches") == str(k), WAIT, f"batch {k} seen")
    client.wait_for(lambda: len([f for g in flips for f in g]) == 2, WAIT, "a flip and a recovery")
    flip, recovery = [f for g in flips for f in g]
    assert (flip.kind, flip.env, flip.step_id) == ("flip", 1, 4)  # confirmed at the third step
    assert (recovery.kind, recovery.env, recovery.steps) == ("recovery", 1, 4)
    steps.publish(encode_table(("step", "nonsense"), np.zeros((2, 2))))
    client.wait_for(
        lambda: detector_values(diags).get("malformed") == "1", WAIT, "the malformed batch counted"
    )
    steps.publish(encode_step(synthetic_batch(9, 2, None, 0.0)))  # and the detector goes on
    client.wait_for(lambda: detector_values(diags).get("batches") == "9", WAIT, "the batch after it")
    assert detector_values(diags)["missed"] == "0"
    steps.publish(encode_step(synthetic_batch(12, 2, None, 0.0)))  # batches 10 and 11 were lost
    client.wait_for(lambda: detector_values(diags).get("batches") == "10", WAIT, "the batch after a gap")
    assert detector_values(diags)["missed"] == "2"


def test_a_service_switch_of_a_free_running_sim_is_detected_within_20k_env_steps(start_node, client):
    # A free-running sim does not wait: a detector slower than the sim falls behind, its queue
    # overflows and it misses batches (seen on a busy 2-core machine with the default model at
    # 2,400 env-steps/s). A smaller model with a shorter warm-up keeps up at 1,600, but on a
    # loaded machine it still misses some (520 of ~6,000 in one CI run).
    # Random actions: no policy learns, so no model drifts off its calibration, and the drift
    # veto (rise_z), picked on learning policies' streams, is off. On this stream in-process
    # (scripts/first_switch_probe.py: this model, 16 envs, a switch to bigleg 8k env-steps into
    # testing, 30 seeds), the veto dropped every alarm after 6 of 29 switches (the first
    # alarm's misfit rose 1.5-2.0); without it all 30 were reported within 4k env-steps, and
    # 30 streams without a switch (100k env-steps each) gave no change.
    model = DynamicsDetectorConfig(hidden_size=64, warmup_steps=24_000, calibration_steps=8_192)
    detector = start_node(
        DETECTOR,
        {
            "methods": ["dynamics"],
            "diagnostics_period_s": 0.2,
            "dynamics.hidden_size": model.hidden_size,
            "dynamics.warmup_steps": model.warmup_steps,
            "dynamics.calibration_steps": model.calibration_steps,
            "dynamics.rise_z": -math.inf,
        },
    )
    start_node("dpa_sim.sim_node", {"num_envs": 16, "autostep_hz": 100.0, "idle_action": "random"})
    changes = client.collect(
        contract.TASK_CHANGE, lambda m: [task_change_from_event(e) for e in decode_events(m)]
    )
    diags = client.collect(contract.DIAGNOSTICS)
    batches = client.collect(contract.STEP, decode_step)
    # The detector learns the vanilla body first (its warm-up and calibration), then is tested.
    # Its phases count transitions, and a missed batch also costs the next one's (a transition
    # needs two batches in a row), so the wait is for its phase, not for a count of batches.
    client.wait_for(
        lambda: detector_values(diags).get("phase.dynamics") == "test",
        180,
        "the dynamics model's warm-up and calibration",
    )
    assert not [c for g in changes for c in g], "a change was reported before any switch"
    reply = client.call_trigger(contract.set_task_service("bigleg"))
    assert reply.success
    switch_at = next(b.env_steps for b in reversed(list(batches)) if b.task == "vanilla")

    # The sim does not wait for the detector: on a busy machine the detector works through a
    # backlog, and some batches never reach it (counted as missed). So the wait
    # is for the detector to have seen 20k env-steps past the switch: its last batch's env-step
    # less every batch it missed, before the switch or after, is a lower bound.
    def seen_past_switch() -> int:
        values = detector_values(diags)
        return int(values.get("env_steps", "0")) - 16 * int(values.get("missed", "0")) - switch_at

    client.wait_for(
        lambda: [c for g in changes for c in g] or seen_past_switch() > 20_000,
        180,
        "the detector to see 20k env-steps past the switch",
    )
    client.wait_for(
        lambda: [c for g in changes for c in g],
        5,
        f"a task change event (switch at {switch_at}; detector: {detector_values(diags)}; "
        f"its log:\n{detector.log_tail()})",
    )
    (change,) = [c for g in changes for c in g]
    assert change.method == "dynamics" and (change.from_task, change.to_task) == ("task_0", "task_1")
    assert 0 < change.env_steps - switch_at <= 20_000
    assert int(detector_values(diags).get("batches", "0")) > 0


def test_a_restarted_detector_goes_on_from_its_checkpoint_or_the_one_before_or_stops_saying_why(
    start_node, client, tmp_path, domain_id
):
    path = tmp_path / "detector_checkpoint.pt"
    config = DetectorConfig(methods=["dynamics"])
    earlier = DetectionSession(config)  # a detector that had seen 7 batches, then stopped
    for k in range(1, 8):
        earlier.observe(synthetic_batch(k, 2, None, 0.0))
    save_checkpoint(earlier, path)
    params = {"methods": ["dynamics"], "diagnostics_period_s": 0.2, "checkpoint_file": str(path)}
    node = start_node(DETECTOR, {**params, "checkpoint_every_s": 0.2})
    diags = client.collect(contract.DIAGNOSTICS)
    client.wait_for(lambda: detector_values(diags).get("batches") == "7", START_WAIT, "the restored count")
    steps = client.publisher(contract.STEP)
    client.wait_for(lambda: steps.get_subscription_count() > 0, WAIT, "the detector to subscribe")
    steps.publish(encode_step(synthetic_batch(8, 2, None, 0.0)))
    client.wait_for(lambda: detector_values(diags).get("batches") == "8", WAIT, "the next batch")
    client.wait_for(
        lambda: load_checkpoint(config, path).value.counters.batches == 8, WAIT, "the node's own checkpoint"
    )
    assert node.stop() == 0

    path.write_bytes(b"not a checkpoint")  # the last one damaged: the one before (7 batches) is used
    fresh = client.collect(contract.DIAGNOSTICS)
    again = start_node(DETECTOR, params, name="detector-again")
    # the 7 batches of the one before, perhaps the last one again (the step topic is latched)
    client.wait_for(lambda: detector_values(fresh).get("batches") in ("7", "8"), START_WAIT, "the one before")
    said = "detector_checkpoint.pt is not a detector checkpoint: not a torch file"
    client.wait_for(lambda: said in again.log_tail(50), WAIT, "the fallback said")
    assert "went back to detector_checkpoint.prev.pt (7 batches" in again.log_tail(50)
    assert (tmp_path / "detector_checkpoint.pt.unreadable").read_bytes() == b"not a checkpoint"
    # Its next checkpoint is a minute away: the state of a clean stop is saved at the stop.
    steps.publish(encode_step(synthetic_batch(20, 2, None, 0.0)))
    client.wait_for(lambda: detector_values(fresh).get("env_steps") == "40", WAIT, "the batch after it")
    assert again.stop() == 0
    assert load_checkpoint(config, path).value.counters.env_steps == 40

    # Neither usable: the node stops at its start with one line, and touches neither file.
    for damaged in (path, path.with_name("detector_checkpoint.prev.pt")):
        damaged.write_bytes(damaged.read_bytes()[:300])
    before = {f.name: f.read_bytes() for f in tmp_path.glob("detector_checkpoint*")}
    args = [f"checkpoint_file:={path}", "methods:=[dynamics]"]
    stopped = subprocess.run(
        [sys.executable, "-m", DETECTOR, "--ros-args", *(a for arg in args for a in ("-p", arg))],
        env=isolated_env(domain_id), capture_output=True, text=True, timeout=START_WAIT,
    )  # fmt: skip
    assert stopped.returncode == UNUSABLE_FILE, stopped.stderr
    assert f"detector_node: {path} is not a detector checkpoint: a torch file cut short" in stopped.stderr
    assert "Traceback" not in stopped.stderr and "weights_only" not in stopped.stderr
    assert {f.name: f.read_bytes() for f in tmp_path.glob("detector_checkpoint*")} == before
