"""The free-running detector_node test's stream, in-process, over many seeds (not run by CI).

    python scripts/first_switch_probe.py bigleg --seeds 1-30
    python scripts/first_switch_probe.py bigleg --seeds 1-30 --set rise_z=-.inf
    python scripts/first_switch_probe.py none --seeds 1-30 --set rise_z=-.inf

16 envs under uniform random actions on vanilla, the test's small dynamics model; at 40k
env-steps (8k into its testing) the body becomes BODY (`none`: no switch, 100k env-steps).
Per seed: the delay of the first change after the switch within 20k env-steps (or
"missed", or a change before the switch), and every alarm's decision: its env-step relative
to the switch, outcome, and the current model's misfit of the window / of the batches before.
"""

from __future__ import annotations

import argparse
import time

import torch

from dpa_bringup.scoreboard.streams import random_actor
from dpa_detector.config import DynamicsDetectorConfig, dynamics_options
from dpa_detector.dynamics_detector import DynamicsResidualDetector
from dpa_sim.morphology import resolve_morphologies
from dpa_sim.robot_batch import RobotBatch

SWITCH_AT, WITHIN, NO_SWITCH_STEPS = 40_000, 20_000, 100_000
TEST_MODEL = {"hidden_size": 64, "warmup_steps": 24_000, "calibration_steps": 8_192}  # the node test's


def probe(body: str, seed: int, config: DynamicsDetectorConfig) -> str:
    bodies = resolve_morphologies(
        ["vanilla"] + ([body] if body != "none" else []), "config/morphologies.yaml"
    )
    end = NO_SWITCH_STEPS if body == "none" else SWITCH_AT + WITHIN
    detector, act = DynamicsResidualDetector(config), random_actor(seed + 1)
    sim = RobotBatch(bodies["vanilla"], num_envs=16, seed=seed)
    batch, _ = sim.reset()
    detector.observe(batch)
    switch_at, result, alarms = None, "missed" if body != "none" else "no change", []
    while batch.env_steps < end:
        switch_to = None
        if body != "none" and switch_at is None and batch.env_steps >= SWITCH_AT:
            switch_to, switch_at = bodies[body], batch.env_steps
        batch, _ = sim.step(act(batch), switch_to=switch_to)
        changes = detector.observe(batch)
        for d in detector.pop_decisions():
            before = d.misfits_before.get(d.task, float("nan"))
            alarms.append(
                f"{d.env_steps - (switch_at or 0):+d}:{d.outcome}:{d.misfits[d.task]:.2f}/{before:.2f}"
            )
        if changes:
            result = f"delay {batch.env_steps - switch_at}" if switch_at else f"change at {batch.env_steps}"
            break
    return f"{result}  [{' '.join(alarms)}]"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("body", help="a body of config/morphologies.yaml or a preset; none: no switch")
    parser.add_argument("--seeds", default="1-30", help="FIRST-LAST")
    parser.add_argument("--set", nargs="*", default=[], metavar="NAME=VALUE", help="dynamics options")
    args = parser.parse_args()
    first, last = (int(s) for s in args.seeds.split("-"))
    try:
        config = dynamics_options(args.set, base=DynamicsDetectorConfig(**TEST_MODEL))
    except ValueError as exc:  # ConfigError too: an unknown name, a wrong type, a bad value
        parser.error(f"--set: {exc}")
    torch.set_num_threads(1)  # as the node runs it
    for seed in range(first, last + 1):
        start = time.monotonic()
        print(
            f"{args.body} seed {seed}: {probe(args.body, seed, config)}  {time.monotonic() - start:.0f} s",
            flush=True,
        )


if __name__ == "__main__":
    main()
