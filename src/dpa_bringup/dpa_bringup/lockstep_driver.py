"""lockstep_driver: answers every sim step batch with an action batch (zero or random).

A stand-in for the learner where only the lockstep traffic matters: the transport
benchmark, and driving a lockstep sim by hand. After `max_batches` answers it prints one
JSON line with its measured rate and exits.

    ros2 run dpa_bringup lockstep_driver --ros-args -p action:=random -p max_batches:=2000
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass

import numpy as np
from rclpy.node import Node

from dpa_msgs_py import contract
from dpa_msgs_py.batch_codec import decode_step, encode_action
from dpa_msgs_py.params import declare_parameters, option
from dpa_msgs_py.records import ActionBatch, MalformedRecord
from dpa_runtime.lockstep import LockstepEndpoint
from dpa_runtime.node_main import run_node


@dataclass
class DriverConfig:
    action: str = option("random", "'zero' or 'random' (uniform in [-1, 1], seeded)")
    seed: int = option(0, "seed of the random actions")
    max_batches: int = option(0, "answer this many batches, print the rate and exit (0: run forever)")
    warmup_batches: int = option(50, "batches answered before the rate is timed")


class LockstepDriver(Node):
    def __init__(self, **node_kwargs) -> None:
        super().__init__("lockstep_driver", **node_kwargs)
        self.config = declare_parameters(self, DriverConfig)
        self._rng = np.random.default_rng(self.config.seed)
        self.lockstep = LockstepEndpoint(
            "lockstep_driver_io", contract.STEP, contract.ACTION, self._on_step, self.context
        )
        self._pub = self.lockstep.publisher
        self.answered = 0
        self.env_steps = 0
        self._t0: float | None = None
        self.done = False
        self.result: dict | None = None

    def _on_step(self, msg) -> None:
        try:
            batch = decode_step(msg)
        except MalformedRecord as err:
            self.get_logger().warning(f"ignored malformed step batch: {err}", throttle_duration_sec=1.0)
            return
        n = batch.num_envs
        shape = (n, batch.shape.act_dim)  # from the batch's layout
        if self.config.action == "random":
            actions = self._rng.uniform(-1.0, 1.0, size=shape)
        else:
            actions = np.zeros(shape)
        self._pub.publish(encode_action(ActionBatch(batch.step_id, actions)))
        self.answered += 1
        if self.answered == self.config.warmup_batches:
            self._t0, self.env_steps = time.perf_counter(), 0
        elif self._t0 is not None:
            self.env_steps += n
        if self.config.max_batches and self.answered >= self.config.warmup_batches + self.config.max_batches:
            elapsed = time.perf_counter() - self._t0
            self.result = {
                "num_envs": n,
                "batches": self.config.max_batches,
                "env_steps_per_s": self.env_steps / elapsed,
            }
            self.done = True

    def destroy_node(self) -> None:
        self.lockstep.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    def print_result(node: LockstepDriver) -> bool:
        if node.done and node.result:
            print(json.dumps(node.result), flush=True)
            node.result = None
        return node.done

    return run_node("lockstep_driver", LockstepDriver, args, until=print_result)


if __name__ == "__main__":
    sys.exit(main())
