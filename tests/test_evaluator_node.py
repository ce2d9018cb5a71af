"""evaluator_node over DDS: a known policy's results match the in-process evaluation exactly;
a policy message that cannot be decoded is counted and skipped; bad parameters are refused."""

from __future__ import annotations

import pytest
from std_msgs.msg import UInt8MultiArray

from dpa_evaluator.config import EvaluatorConfig
from dpa_evaluator.evaluation import evaluate_policy
from dpa_learner.policy import ActorCritic
from dpa_msgs_py import contract
from dpa_msgs_py.event_codec import decode_events, eval_result_from_event
from dpa_msgs_py.policy_codec import encode_policy
from dpa_msgs_py.records import PolicyWeights

EVALUATOR = contract.EVALUATOR_NODE.module
PARAMS = {"eval_episodes": 3, "max_episode_steps": 80, "tasks": ["vanilla", "bigleg"]}
WAIT = 60


def known_policy(eval_index: int) -> PolicyWeights:
    policy = ActorCritic(17, 6, [32, 32], init_log_std=-1.0, seed=11)
    tensors = {k: v.detach().numpy().copy() for k, v in policy.state_dict().items()}
    return PolicyWeights(eval_index, 50_000 * (eval_index + 1), 24, "vanilla", 11, tensors)


def evaluator_values(diags):
    mine = [e for group in list(diags) for e in group if e.name == contract.EVALUATOR_NODE.name]
    return mine[-1].values if mine else {}


def test_results_match_in_process_and_a_broken_policy_is_skipped(start_node, client):
    start_node(EVALUATOR, PARAMS)
    results = client.collect(contract.EVAL, lambda m: [eval_result_from_event(e) for e in decode_events(m)])
    diags = client.collect(contract.DIAGNOSTICS, decode_events)
    policies = client.publisher(contract.POLICY)
    client.wait_for(lambda: policies.get_subscription_count() > 0, WAIT, "the evaluator to subscribe")

    broken = UInt8MultiArray()
    broken.data = b"\x10\x00\x00\x00\x00\x00\x00\x00not a safetensors header at all"
    policies.publish(broken)
    client.wait_for(lambda: evaluator_values(diags).get("skipped") == "1", WAIT, "the broken policy skipped")

    policies.publish(encode_policy(known_policy(0)))
    client.wait_for(lambda: results, WAIT, "the evaluation of policy 0")
    expected = evaluate_policy(known_policy(0), EvaluatorConfig(**PARAMS))
    assert results[0] == expected and [r.task for r in expected] == ["vanilla", "bigleg"]

    policies.publish(encode_policy(known_policy(1)))  # the node goes on after the broken one
    client.wait_for(lambda: len(results) == 2, WAIT, "the evaluation of policy 1")
    assert results[1] == evaluate_policy(known_policy(1), EvaluatorConfig(**PARAMS))
    client.wait_for(lambda: evaluator_values(diags).get("evaluated") == "2", WAIT, "2 evaluated")


@pytest.mark.parametrize(
    "args, match",
    [
        (["-p", "eval_episodes:=0"], "eval_episodes must be >= 1"),
        (["-p", "tasks:=[vanilla,unicorn]"], "unknown task"),
    ],
)
def test_bad_configuration_is_refused_at_start(refuses_configuration, args, match):
    refuses_configuration(EVALUATOR, args, match)
