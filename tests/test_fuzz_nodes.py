"""Nothing lost, nothing silent: every node, sent malformed messages on every topic it reads
(contract.READERS), refuses and counts each one (`malformed` on /diagnostics, exactly the
number sent) and goes on doing its job: the sim steps on good actions, the learner goes on
updating, the evaluator scores the next good policy, the detector counts the good batches,
`dpa events` prints every status. Each node's subscriptions in the graph are the contract's
list, so a topic a node starts to read is fuzzed here by construction.

DPA_FUZZ_MESSAGES sets the messages per topic (the soak, scripts/fuzz_soak.py, sends more);
with DPA_FUZZ_REPORT=FILE each test adds what it sent, by topic and kind, to FILE (JSON lines).
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import threading
from collections import Counter

import numpy as np
import pytest

from dpa_bringup.malformed_messages import (
    example_eval,
    example_policy,
    example_step,
    example_task_change,
    junk_events,
    malformed,
    wrong_shape_table,
)
from dpa_bringup.node_process import isolated_env
from dpa_evaluator.config import EvaluatorConfig
from dpa_evaluator.evaluation import evaluate_policy
from dpa_msgs_py import contract
from dpa_msgs_py.batch_codec import decode_step, encode_action
from dpa_msgs_py.event_codec import decode_events, eval_result_from_event
from dpa_msgs_py.policy_codec import decode_policy
from dpa_msgs_py.records import ActionBatch, MalformedRecord

MESSAGES = int(os.environ.get("DPA_FUZZ_MESSAGES", "40"))  # per topic and node
BURST = 20  # sent at once, then counted: within every reader's queue (contract read_depth)
WAIT = 60.0
START_WAIT = 120.0  # a node's start on a loaded machine: imports (torch), DDS discovery
MALFORMED = contract.MALFORMED_KEY


def node_values(diags: list, node: str) -> dict[str, str]:
    """The values of `node`'s latest /diagnostics status ({} before its first)."""
    mine = [e for m in list(diags) for e in decode_events(m) if e.name == node]
    return mine[-1].values if mine else {}


def count_of(diags: list, node: str, key: str) -> int:
    return int(node_values(diags, node).get(key, "-1"))


def subscriptions(client, node: str) -> set[str]:
    """The topics `node` and its lockstep endpoint subscribe to, as the graph says."""
    names = [n for n, _ in client.node.get_node_names_and_namespaces() if n in (node, f"{node}_lockstep")]
    return {t for n in names for t, _ in client.node.get_subscriber_names_and_types_by_node(n, "/")}


def assert_reads_what_the_contract_says(client, node: str) -> None:
    expected = {t.name for t in contract.READERS[node]}
    client.wait_for(
        lambda: subscriptions(client, node) == expected, WAIT, f"{node}'s subscriptions {expected}"
    )


@pytest.fixture
def report():
    """report(node, topic, kinds): what a test sent, for the soak's tally (DPA_FUZZ_REPORT)."""
    path = os.environ.get("DPA_FUZZ_REPORT")

    def add(node: str, topic: str, kinds: Counter, **outcome) -> None:
        if path:
            with open(path, "a", encoding="utf-8") as f:
                row = {"node": node, "topic": topic, "sent": sum(kinds.values()), "kinds": kinds, **outcome}
                f.write(json.dumps(row) + "\n")

    return add


def fuzz(client, node: str, topic: contract.Topic, make, diags, counted: str, after_burst=None) -> Counter:
    """Send MESSAGES malformed messages on `topic` (make() -> (kind, message)) in bursts of
    BURST; after each burst, wait until `node` has counted every one under `counted` (and no
    more), then call after_burst() (a good message, say, that the node must act on)."""
    # as deep as the readers' queues: a publisher that kept only its last message would drop
    # the others of a burst before they are delivered (KEEP_LAST: newer replaces unacknowledged)
    publisher = client.node.create_publisher(topic.msg_type, topic.name, topic.reader_qos)
    client.wait_for(lambda: publisher.get_subscription_count() > 0, WAIT, f"{node} on {topic.name}")
    client.wait_for(
        lambda: count_of(diags, node, counted) >= 0, WAIT, f"{node}'s {counted!r} on /diagnostics"
    )
    start = count_of(diags, node, counted)
    kinds: Counter = Counter()
    while (sent := sum(kinds.values())) < MESSAGES:
        for _ in range(min(BURST, MESSAGES - sent)):
            kind, msg = make()
            kinds[kind] += 1
            publisher.publish(msg)
        expected = start + sum(kinds.values())
        try:
            client.wait_for(lambda n=expected: count_of(diags, node, counted) >= n, WAIT)
        except TimeoutError:
            pytest.fail(
                f"{node} counted {count_of(diags, node, counted)} of {expected} on {topic.name}: {kinds}"
            )
        assert count_of(diags, node, counted) == expected, f"counted more than sent: {kinds}"
        if after_burst is not None:
            after_burst()
    return kinds


def test_the_sim_refuses_every_malformed_action_and_steps_on_the_good_ones(start_node, client, report):
    envs = 3
    start_node("dpa_sim.sim_node", {"num_envs": envs, "diagnostics_period_s": 0.1})
    steps = client.collect(contract.STEP, decode_step)
    diags = client.collect(contract.DIAGNOSTICS)
    actions = client.publisher(contract.ACTION)
    client.wait_for(lambda: steps, START_WAIT, "the sim's first batch")
    assert_reads_what_the_contract_says(client, contract.SIM_NODE.name)
    first, rng, name = steps[-1].step_id, random.Random(1), contract.SIM_NODE.name

    def good():
        return encode_action(ActionBatch(steps[-1].step_id, np.full((envs, 6), 0.5)))

    def make():  # the sim knows its shape: a whole table of another shape is malformed too
        return (
            malformed(contract.ACTION, good(), rng) if rng.random() < 0.7 else wrong_shape_table(good(), rng)
        )

    stepped = []

    def step_on_a_good_action() -> None:
        count = len(steps)
        actions.publish(good())
        client.wait_for(lambda: len(steps) > count, WAIT, "the batch after a good action")
        stepped.append(steps[-1].step_id)

    kinds = fuzz(client, name, contract.ACTION, make, diags, MALFORMED, step_on_a_good_action)
    assert stepped == list(range(first + 1, first + 1 + len(stepped)))
    steps_done = str(envs * len(stepped))
    client.wait_for(lambda: node_values(diags, name).get("env_steps") == steps_done, WAIT, "the env-steps")
    values = node_values(diags, name)
    assert values[MALFORMED] == values["rejected_actions"] == str(sum(kinds.values()))
    assert values["stale_actions"] == "0"
    report(name, contract.ACTION.name, kinds, stepped=len(stepped))


ENDLESS_LEARNER = {
    "total_env_steps": 10_000_000,
    "ppo.num_steps": 16,
    "ppo.num_minibatches": 2,
    "ppo.update_epochs": 1,
    "eval_every": 0,
    "task_source": "detector",  # so it reads /dpa/task_change too
    "detector_method": "dynamics",
    "ppo.update_backend": "eager",  # what is fuzzed is its input, not the update: no graphs to build
}


def is_step_batch(msg) -> bool:
    """Whether a message on /dpa/step is a step batch (those sent here arrive there too)."""
    try:
        decode_step(msg)
    except MalformedRecord:
        return False
    return True


def test_the_learner_refuses_every_malformed_message_and_goes_on_updating(
    start_node, client, tmp_path, report
):
    name = contract.LEARNER_NODE.name
    learner = start_node("dpa_learner.learner_node", {"out_dir": str(tmp_path / "run")} | ENDLESS_LEARNER)
    diags = client.collect(contract.DIAGNOSTICS)
    stats = client.collect(contract.LEARNER_STATS)
    raw_steps = client.collect(contract.STEP)
    client.wait_for(lambda: node_values(diags, name), START_WAIT, "the learner's diagnostics")
    assert_reads_what_the_contract_says(client, name)
    rng = random.Random(2)
    sent: dict[str, Counter] = {t.name: Counter() for t in contract.READERS[name]}

    def fuzz_all(step) -> None:
        makers = {
            contract.STEP: step,
            contract.EVAL: lambda: malformed(contract.EVAL, example_eval(), rng),
            contract.TASK_CHANGE: lambda: malformed(contract.TASK_CHANGE, example_task_change(), rng),
        }
        for topic in contract.READERS[name]:
            sent[topic.name] += fuzz(client, name, topic, makers[topic], diags, f"{MALFORMED}.{topic.name}")

    # Before its first batch: it knows no shape yet, so only what breaks the layout or values.
    fuzz_all(lambda: malformed(contract.STEP, example_step(5), rng))
    assert node_values(diags, name)["updates"] == "0" and learner.alive()

    start_node("dpa_sim.sim_node", {"num_envs": 2, "max_episode_steps": 20})
    client.wait_for(lambda: len(stats) >= 2, START_WAIT, "the learner's first updates")
    client.wait_for(lambda: is_step_batch(raw_steps[-1]), WAIT, "a batch of the sim's here too")

    sim_batch = next(m for m in reversed(list(raw_steps)) if is_step_batch(m))  # the sim's last

    def step():  # a batch of the sim's broken, or a whole one of another shape
        return (
            malformed(contract.STEP, sim_batch, rng)
            if rng.random() < 0.7
            else wrong_shape_table(sim_batch, rng)
        )

    fuzz_all(step)
    before = len(stats)
    client.wait_for(lambda: len(stats) >= before + 3, WAIT, "3 more updates after the malformed messages")
    values = node_values(diags, name)
    assert int(values["updates"]) >= 2 and values["task"] == "task_0"  # a broken change was no change
    assert values[MALFORMED] == str(sum(sum(k.values()) for k in sent.values()))
    assert learner.alive()
    for topic, kinds in sent.items():
        report(name, topic, kinds, updates=int(values["updates"]))


def test_the_evaluator_refuses_every_malformed_policy_and_scores_the_next_good_one(
    start_node, client, report
):
    name = contract.EVALUATOR_NODE.name
    params = {"eval_episodes": 2, "max_episode_steps": 30, "tasks": ["vanilla"]}
    start_node(contract.EVALUATOR_NODE.module, params)
    results = client.collect(contract.EVAL, lambda m: [eval_result_from_event(e) for e in decode_events(m)])
    diags = client.collect(contract.DIAGNOSTICS)
    client.wait_for(lambda: node_values(diags, name), START_WAIT, "the evaluator's diagnostics")
    assert_reads_what_the_contract_says(client, name)
    rng = random.Random(3)
    good = client.publisher(contract.POLICY)
    scored = []

    def score_a_good_policy() -> None:  # each one as in-process: nothing of the junk stuck
        policy = example_policy(len(scored))
        good.publish(policy)
        client.wait_for(lambda: len(results) > len(scored), WAIT, f"the evaluation of policy {len(scored)}")
        assert results[len(scored)] == evaluate_policy(decode_policy(policy), EvaluatorConfig(**params))
        scored.append(len(scored))

    score_a_good_policy()
    kinds = fuzz(
        client,
        name,
        contract.POLICY,
        lambda: malformed(contract.POLICY, example_policy(), rng),
        diags,
        MALFORMED,
        score_a_good_policy,
    )
    client.wait_for(lambda: node_values(diags, name).get("evaluated") == str(len(scored)), WAIT, "all scored")
    assert node_values(diags, name)[MALFORMED] == str(sum(kinds.values()))
    report(name, contract.POLICY.name, kinds, evaluated=len(scored))


def test_the_detector_refuses_every_malformed_batch_and_counts_the_good_ones(start_node, client, report):
    name = contract.DETECTOR_NODE.name
    start_node(contract.DETECTOR_NODE.module, {"methods": ["reward"], "diagnostics_period_s": 0.1})
    diags = client.collect(contract.DIAGNOSTICS)
    client.wait_for(lambda: node_values(diags, name), START_WAIT, "the detector's diagnostics")
    assert_reads_what_the_contract_says(client, name)
    rng = random.Random(4)
    good = client.publisher(contract.STEP)
    seen = []

    def one_good_batch() -> None:
        seen.append(len(seen) + 1)
        good.publish(example_step(seen[-1]))
        client.wait_for(lambda: node_values(diags, name).get("batches") == str(len(seen)), WAIT, "the batch")

    # before its first batch: no shape known yet, only broken layouts and values
    kinds = fuzz(
        client, name, contract.STEP, lambda: malformed(contract.STEP, example_step(1), rng), diags, MALFORMED
    )
    one_good_batch()

    def step():
        batch = example_step(len(seen) + 1)
        return malformed(contract.STEP, batch, rng) if rng.random() < 0.7 else wrong_shape_table(batch, rng)

    kinds += fuzz(client, name, contract.STEP, step, diags, MALFORMED, one_good_batch)
    values = node_values(diags, name)
    assert values[MALFORMED] == str(sum(kinds.values())) and values["missed"] == "0"
    assert values["batches"] == str(len(seen)) and values["env_steps"] == str(2 * len(seen))
    report(name, contract.STEP.name, kinds, batches=len(seen))


def test_dpa_events_prints_every_status_of_junk_event_messages(client, domain_id, report):
    rng = random.Random(5)
    messages = {t.name: [junk_events(rng) for _ in range(MESSAGES)] for t in contract.EVENTS_COMMAND_READS}
    statuses = {topic: sum(len(m.status) for m in sent) for topic, sent in messages.items()}
    watch = subprocess.Popen(
        ["dpa", "events", "--count", str(sum(statuses.values()))],
        env=isolated_env(domain_id),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(watch.stdout), daemon=True)
    reader.start()
    try:
        publishers = {
            t.name: client.node.create_publisher(t.msg_type, t.name, t.reader_qos)
            for t in contract.EVENTS_COMMAND_READS
        }
        for topic, publisher in publishers.items():
            client.wait_for(
                lambda p=publisher: p.get_subscription_count() > 0, START_WAIT, f"dpa events on {topic}"
            )
        printed = 0
        for first in range(0, MESSAGES, BURST):  # in bursts, as the nodes are sent theirs
            for topic, publisher in publishers.items():
                for msg in messages[topic][first : first + BURST]:
                    publisher.publish(msg)
                    printed += len(msg.status)
            client.wait_for(lambda n=printed: len(lines) >= n, WAIT, f"{printed} lines printed")
        assert watch.wait(WAIT) == 0, watch.stderr.read()[-2000:]
        reader.join(WAIT)
    finally:
        watch.kill()
    assert "Traceback" not in watch.stderr.read()
    assert len(lines) == printed  # one line each, however much junk its name and message hold
    assert {t: sum(line.startswith(f"{t} ") for line in lines) for t in statuses} == statuses
    for topic, sent in messages.items():
        report("dpa events", topic, Counter({"junk_events": len(sent)}), printed=statuses[topic])
