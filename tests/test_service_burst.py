"""Every service call answered: three clients fire 50 calls each, all at once, at the sim's and
the learner's Trigger services, and every call gets its reply within 5 s. rclpy's default
service QoS keeps 10 requests (and a client 10 replies): the sim answered 32 of 150, the
others waited forever. Servers and these clients queue contract.service_qos()'s depth."""

from __future__ import annotations

import threading
import time

import numpy as np
from std_srvs.srv import Trigger

from dpa_bringup.graph_client import GraphClient
from dpa_msgs_py import contract
from dpa_msgs_py.batch_codec import decode_step, encode_action
from dpa_msgs_py.event_codec import decode_events
from dpa_msgs_py.records import ActionBatch

CLIENTS, CALLS = 3, 50
ANSWER_WITHIN_S = 5.0
START_WAIT = 120.0  # a node's start on a loaded machine (imports, DDS discovery)


def burst(graphs: list[GraphClient], services: list[str]) -> tuple[list[Trigger.Response | None], float]:
    """Each graph client fires CALLS calls, cycling through `services` (each client from
    another one on), every client from its own thread at the same moment; the replies
    (None: none within ANSWER_WITHIN_S) and the seconds until the last came."""
    deep = contract.service_qos()  # a client with many calls in flight needs room for their replies
    callers = [[g.node.create_client(Trigger, s, qos_profile=deep) for s in services] for g in graphs]
    for caller in (c for row in callers for c in row):
        assert caller.wait_for_service(timeout_sec=START_WAIT), f"{caller.srv_name} is not up"
    futures: list = []
    go = threading.Barrier(len(graphs))

    def fire(row: int) -> None:
        go.wait()
        for k in range(CALLS):
            futures.append(callers[row][(k + row) % len(services)].call_async(Trigger.Request()))

    threads = [threading.Thread(target=fire, args=(row,)) for row in range(len(graphs))]
    t0 = time.monotonic()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    while time.monotonic() - t0 < ANSWER_WITHIN_S and not all(f.done() for f in futures):
        time.sleep(0.01)
    took = time.monotonic() - t0
    return [f.result() if f.done() else None for f in futures], took


def graph_clients(client: GraphClient, domain_id: int) -> list[GraphClient]:
    return [client, *(GraphClient(f"dpa_test_burst_{i}", domain_id=domain_id) for i in range(1, CLIENTS))]


def sim_values(diags) -> dict[str, str]:
    mine = [e for m in list(diags) for e in decode_events(m) if e.name == contract.SIM_NODE.name]
    return mine[-1].values if mine else {}


def test_a_burst_of_calls_at_the_sim_while_it_steps_is_answered_in_full(start_node, client, domain_id):
    start_node("dpa_sim.sim_node", {"num_envs": 4, "diagnostics_period_s": 0.2})
    steps = client.collect(contract.STEP, decode_step)
    tasks = client.collect(contract.TASK, lambda m: m.data)
    diags = client.collect(contract.DIAGNOSTICS)
    actions = client.publisher(contract.ACTION)
    answering = threading.Event()
    answering.set()

    def lockstep() -> None:  # a learner of zeros, so the services compete with the physics
        answered = -1
        while answering.is_set():
            batch = steps[-1] if steps else None
            if batch is not None and batch.step_id != answered:
                actions.publish(encode_action(ActionBatch(batch.step_id, np.zeros((4, 6)))))
                answered = batch.step_id
            time.sleep(0.001)

    driver = threading.Thread(target=lockstep, daemon=True)
    driver.start()
    graphs = graph_clients(client, domain_id)
    try:
        client.wait_for(lambda: len(steps) > 20, START_WAIT, "the lockstep under way")
        services = [contract.set_task_service("vanilla"), contract.set_task_service("bigleg")]
        replies, took = burst(graphs, [*services, contract.SIM_RESET_SERVICE])
    finally:
        answering.clear()
        driver.join(5)
        for g in graphs[1:]:
            g.close()
    answered = [r for r in replies if r is not None]
    assert len(answered) == CLIENTS * CALLS, f"{len(answered)} of {len(replies)} answered in {took:.1f} s"
    assert all(r.success and r.message for r in answered), {r.message for r in answered if not r.success}
    switched = sum("switched" in r.message for r in answered)
    assert switched > 0 and sum("reset 4 envs" in r.message for r in answered) == CALLS
    # The sim ends on the task of its last switch, and says so everywhere alike.
    client.wait_for(
        lambda: sim_values(diags).get("task_switches") == str(switched), 20, f"{switched} switches counted"
    )
    final = sim_values(diags)["task"]
    assert tasks[-1] == final and steps[-1].task == final
    other = "bigleg" if final == "vanilla" else "vanilla"
    assert client.call_trigger(contract.set_task_service(other)).success
    client.wait_for(
        lambda: sim_values(diags).get("task") == other and tasks[-1] == other, 20, "the last call"
    )


def test_a_burst_of_calls_at_the_anchor_store_is_answered_in_full(start_node, client, domain_id, tmp_path):
    learner = {
        "out_dir": str(tmp_path / "run"),
        "total_env_steps": 10_000_000,
        "ppo.num_steps": 16,
        "ppo.num_minibatches": 2,
        "ppo.update_epochs": 1,
        "eval_every": 0,
        "ppo.update_backend": "eager",  # what is tested is its services: no graphs to build
    }
    start_node("dpa_learner.learner_node", learner)
    graphs = graph_clients(client, domain_id)
    services = [contract.ANCHORS_LIST_SERVICE, contract.ANCHORS_SAVE_SERVICE, contract.ANCHORS_UNPIN_SERVICE]
    try:
        # Before the learner has a batch (no policy yet): every call refused, saying why.
        early, _ = burst(graphs, services)
        assert all(r is not None for r in early), f"{early.count(None)} of {len(early)} unanswered"
        assert {(r.success, r.message) for r in early} == {
            (False, "no batch received yet: the learner has not started")
        }
        start_node("dpa_sim.sim_node", {"num_envs": 2, "max_episode_steps": 20})
        stats = client.collect(contract.LEARNER_STATS)
        client.wait_for(lambda: stats, START_WAIT, "a first PPO update")
        replies, took = burst(graphs, services)  # while it trains: the calls wait for its lock
    finally:
        for g in graphs[1:]:
            g.close()
    answered = [r for r in replies if r is not None]
    assert len(answered) == CLIENTS * CALLS, f"{len(answered)} of {len(replies)} answered in {took:.1f} s"
    # a save may be refused (no return estimate yet), saying so; the listings are JSON
    refused = {r.message for r in answered if not r.success}
    assert all(m.startswith("no return estimate") for m in refused), refused
    assert sum(r.success and r.message.startswith("[") for r in answered) == CALLS
