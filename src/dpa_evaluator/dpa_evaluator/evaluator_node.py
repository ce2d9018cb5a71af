"""evaluator_node: every policy on /dpa/policy, evaluated on every task's body, on /dpa/eval.

    ros2 run dpa_evaluator evaluator_node --ros-args -p eval_episodes:=8 -p "tasks:=[vanilla,bigleg]"
    ros2 topic echo /dpa/eval

It never touches the training sim: it steps bodies of its own (see the package docstring).
A policy message that cannot be decoded, or whose tensors are no actor-critic's, is logged,
counted (`skipped` and `malformed` on /diagnostics) and skipped. A policy seen twice (the topic
is latched) is evaluated once; another policy under the same seed, index and env-steps is
evaluated too. With `out_dir`, the results also go to OUT_DIR/eval.jsonl and
OUT_DIR/tensorboard/evaluator.
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from pathlib import Path

import torch
from rclpy.node import Node

from dpa_evaluator.config import EvaluatorConfig
from dpa_evaluator.policy_evaluator import PolicyEvaluator
from dpa_msgs_py import contract
from dpa_msgs_py.event_codec import encode_events, eval_result_event
from dpa_msgs_py.params import declare_parameters
from dpa_msgs_py.policy_codec import decode_policy, policy_to_bytes
from dpa_msgs_py.records import Event, MalformedRecord
from dpa_runtime import float_kernels
from dpa_runtime.node_main import run_node

NAME = contract.EVALUATOR_NODE.name


class EvaluatorNode(Node):
    def __init__(self, **node_kwargs) -> None:
        super().__init__(NAME, **node_kwargs)
        self.config = declare_parameters(self, EvaluatorConfig)
        self.config.validate()
        float_kernels.use_for_node(self.config.float_kernels)  # before its first torch operation
        torch.set_num_threads(self.config.torch_threads)
        os.nice(self.config.nice)  # training first: an evaluation may come back a little later
        self.evaluated = self.skipped = 0
        self.busy_s = 0.0
        self._seen: dict[tuple[int, int, int], bytes] = {}  # (seed, eval index, env-steps): digest
        # eval.jsonl, TensorBoard and videos, as `dpa train` writes them
        out = Path(self.config.out_dir) if self.config.out_dir else None
        self.evaluator = PolicyEvaluator(self.config, out, self.get_logger().warning)
        self._pub_eval = self.create_publisher(contract.EVAL.msg_type, contract.EVAL.name, contract.EVAL.qos)
        self._pub_diag = self.create_publisher(
            contract.DIAGNOSTICS.msg_type, contract.DIAGNOSTICS.name, contract.DIAGNOSTICS.qos
        )
        self.create_subscription(
            contract.POLICY.msg_type, contract.POLICY.name, self._on_policy, contract.POLICY.reader_qos
        )
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(
            f"evaluating every policy on {contract.POLICY.name} on {self.config.tasks}, "
            f"{self.config.eval_episodes} episodes each; float kernels {float_kernels.describe()}"
        )

    def _on_policy(self, msg) -> None:
        t0 = time.perf_counter()
        try:
            weights = decode_policy(msg)
            key = (weights.seed, weights.eval_index, weights.env_steps)
            digest = hashlib.blake2b(policy_to_bytes(weights), digest_size=16).digest()
            # the same policy again (the topic is latched) was evaluated already; another one
            # under the same key (a learner resumed from before it) is evaluated afresh
            if self._seen.get(key) == digest:
                return
            results = self.evaluator.evaluate(weights)
        except (MalformedRecord, ValueError) as err:
            self.skipped += 1
            self.get_logger().error(f"skipped a policy that cannot be evaluated: {err}")
            return
        self._seen[key] = digest
        self.evaluated += 1
        self.busy_s += time.perf_counter() - t0
        self._pub_eval.publish(
            encode_events([eval_result_event(r) for r in results], NAME, self.get_clock().now().to_msg())
        )
        self.get_logger().info("; ".join(eval_result_event(r).message for r in results))

    def _publish_diagnostics(self) -> None:
        values = {
            "evaluated": str(self.evaluated),
            "skipped": str(self.skipped),
            contract.MALFORMED_KEY: str(self.skipped),  # every node's name for what it refused
            "s_per_policy": f"{self.busy_s / max(self.evaluated, 1):.3f}",
        }
        message = f"{self.evaluated} policies evaluated, {self.skipped} skipped"
        self._pub_diag.publish(
            encode_events([Event(NAME, message, values)], NAME, self.get_clock().now().to_msg())
        )

    def destroy_node(self) -> None:
        self.evaluator.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(contract.EVALUATOR_NODE.executable, EvaluatorNode, args)


if __name__ == "__main__":
    sys.exit(main())
