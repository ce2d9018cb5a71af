"""learner_node with sim_node, for real: identical numbers to the in-process run, and the
anchor-store services over DDS."""

from __future__ import annotations

import json
import subprocess
import time

import pytest
import yaml
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from dpa_bringup.run_plan import RunOverrides, override, plan_for_training, plan_from_doc, read_experiment
from dpa_bringup.train import train_in_process, train_with_ros
from dpa_msgs_py import contract
from dpa_msgs_py.event_codec import decode_events, update_stats_from_event
from dpa_msgs_py.params import nest, to_flat
from dpa_msgs_py.record_log import read_evaluations, read_metrics
from dpa_msgs_py.records import TIMING_FIELDS
from dpa_runtime.run_status import read_status

pytestmark = pytest.mark.nodes  # the learner node, alone or in `dpa train --ros` runs

SIM, LEARNER = contract.SIM_NODE.name, contract.LEARNER_NODE.name

SHORT_RUN = {
    "total_env_steps": 1024,
    "ppo.num_steps": 32,
    "ppo.num_minibatches": 4,
    "ppo.update_epochs": 2,
    "anchor.tau": [-1e9, -1e9],
    "anchor.good_window": 2,
    "eval_every": 256,  # 4 policies evaluated on both bodies, and they choose the anchor
}
# For the tests whose subject is not the compiled update (SHORT_RUN's default, which the first
# test below runs through ROS): each process would build its graphs, seconds of CPU each.
EAGER = {"ppo.update_backend": "eager"}
# A learner that runs until the test stops it, updating every 16 env-steps of each env.
ENDLESS_RUN = {
    "total_env_steps": 10_000_000,
    "ppo.num_steps": 16,
    "ppo.num_minibatches": 2,
    "ppo.update_epochs": 1,
} | EAGER
# Every policy a candidate, scored by its training returns: no evaluator in these tests.
EVERY_POLICY_GOOD = {"anchor.tau": [-1e9, -1e9], "anchor.good_window": 1, "eval_every": 0}


def short_plan(repo_root, learner: dict | None = None):
    """config/learner.yaml, short: 4 envs, episodes of 40 steps, SHORT_RUN (and `learner`)."""
    setting = {SIM: {"num_envs": 4, "max_episode_steps": 40}, LEARNER: nest(SHORT_RUN | (learner or {}))}
    doc = override(read_experiment(repo_root / "config" / "learner.yaml"), RunOverrides(3, switch_every=512))
    return plan_from_doc(override(doc, RunOverrides(setting=setting)))


def rows(path):
    return [
        {k: v for k, v in json.loads(line).items() if k not in TIMING_FIELDS}
        for line in path.read_text().splitlines()
    ]


@pytest.mark.parametrize("consolidation", [False, True], ids=["dpa", "with-policy-consolidation"])
def test_ros_run_gives_the_in_process_numbers(repo_root, tmp_path, consolidation):
    # Policy Consolidation's parameters reach the node through the parameter file too (eager:
    # the compiled path through ROS is the case without; compiled consolidation, test_update_backend).
    plan = short_plan(
        repo_root, {"consolidation.enabled": True, "consolidation.depth": 3} | EAGER if consolidation else {}
    )
    assert train_in_process(plan, tmp_path / "inproc", progress=False) == 0
    assert train_with_ros(plan, tmp_path / "ros", progress=False, timeout_s=240) == 0
    a, b = rows(tmp_path / "inproc" / "metrics.jsonl"), rows(tmp_path / "ros" / "metrics.jsonl")
    assert len(a) == 8 and a == b
    assert all((r["kl_hidden"] is not None) == consolidation for r in a)
    evaluations = [read_evaluations(tmp_path / mode / "eval.jsonl") for mode in ("inproc", "ros")]
    assert len(evaluations[0]) == 4 * 2 and evaluations[0] == evaluations[1]  # every number identical
    assert {(e.eval_index, e.task) for e in evaluations[0]} == {
        (i, t) for i in range(4) for t in ("vanilla", "bigleg")
    }
    assert [e.env_steps for e in evaluations[0][::2]] == [256, 512, 768, 1024]
    assert {r["task"] for r in a} == {"vanilla", "bigleg"}
    assert any(r["kl_anchor"] > 0 and r["anchor_lambda"] == 1.0 for r in a)  # the anchor path ran too


def test_portable_kernels_give_one_runs_numbers_in_process_and_through_ros_and_others_than_native(
    repo_root, tmp_path
):
    """float_kernels reaches every process of a run, the nodes `dpa train --ros` starts too
    (torch in this test process runs the native kernels already, so each run is a `dpa train`)."""
    plan = short_plan(repo_root, EAGER)
    runs = {}
    for mode, ros in (("portable", False), ("portable", True), ("native", False)):
        config = tmp_path / f"{mode}.yaml"
        doc = {
            name: {"ros__parameters": nest(to_flat(cfg))}
            for name, cfg in ((SIM, plan.sim), (LEARNER, plan.learner))
        }
        doc[LEARNER]["ros__parameters"]["float_kernels"] = mode
        config.write_text(yaml.safe_dump(doc))
        out = tmp_path / f"{mode}-{'ros' if ros else 'inproc'}"
        args = [
            "dpa",
            "train",
            "--config",
            str(config),
            "--out",
            str(out),
            "--quiet",
            *(["--ros"] if ros else []),
        ]
        done = subprocess.run(args, capture_output=True, text=True, timeout=240)
        assert done.returncode == 0, done.stderr[-2000:]
        runs[out.name] = (rows(out / "metrics.jsonl"), read_evaluations(out / "eval.jsonl"))
    assert len(runs["portable-inproc"][0]) == 8 and runs["portable-inproc"] == runs["portable-ros"]
    assert runs["portable-inproc"][0] != runs["native-inproc"][0]  # the kernels took: other sums
    machines = {mode: read_status(tmp_path / f"{mode}-inproc").machines for mode in ("portable", "native")}
    assert "(DEFAULT, MKL compatible)" in machines["portable"][0]
    assert "DEFAULT, MKL" not in machines["native"][0]
    logs = {
        node: (tmp_path / "portable-ros" / f"{node}.log").read_text()
        for node in ("learner_node", "evaluator_node")
    }
    assert "float kernels: portable (DEFAULT, MKL compatible)" in logs["learner_node"]
    assert "float kernels DEFAULT, MKL compatible" in logs["evaluator_node"]


def test_an_evaluator_that_comes_late_still_scores_every_policy_as_in_process(
    repo_root, start_node, tmp_path
):
    """With an evaluator expected (dpa up, dpa train --ros), the learner's first batch waits
    for it: otherwise the first policies, published before DDS matched it, are scored by their
    training return and the run differs from in-process (seen at update 2)."""
    plan = short_plan(repo_root, EAGER)
    assert train_in_process(plan, tmp_path / "inproc", progress=False) == 0
    params = tmp_path / "params.yaml"
    plan_for_training(plan).placed(tmp_path / "ros").write_params(params)
    start_node("dpa_sim.sim_node", params_file=params)
    node = start_node("dpa_learner.learner_node", params_file=params)
    deadline = time.monotonic() + 60
    while "waiting for the evaluator" not in node.log_tail(50):
        assert node.alive() and time.monotonic() < deadline, node.log_tail()
        time.sleep(0.1)
    time.sleep(2.0)  # the sim has sent its first batch: only the evaluator is missing
    start_node("dpa_evaluator.evaluator_node", params_file=params)
    assert node.proc.wait(120) == 0, node.log_tail()
    a, b = rows(tmp_path / "inproc" / "metrics.jsonl"), rows(tmp_path / "ros" / "metrics.jsonl")
    assert len(a) == 8 and a == b
    assert "no evaluator on" not in node.log_tail(100)


def test_a_learner_told_to_wait_for_an_evaluator_that_never_comes_goes_on(start_node, tmp_path):
    params = {"out_dir": str(tmp_path / "learner"), "wait_for_evaluator": True, "eval_wait_s": 1.0}
    params |= {"total_env_steps": 256, "eval_every": 128, "ppo.num_steps": 32, "ppo.update_epochs": 1} | EAGER
    start_node("dpa_sim.sim_node", {"num_envs": 4, "max_episode_steps": 20})
    node = start_node("dpa_learner.learner_node", params)
    assert node.proc.wait(120) == 0, node.log_tail()
    log = node.log_path.read_text()
    assert "waiting for the evaluator" in log and "no evaluator on /dpa/policy within 1 s: going on" in log
    assert len(rows(tmp_path / "learner" / "metrics.jsonl")) == 2


def test_anchor_store_services(start_node, client, tmp_path):
    start_node("dpa_sim.sim_node", {"num_envs": 2, "max_episode_steps": 20})
    start_node(
        "dpa_learner.learner_node",
        {"out_dir": str(tmp_path / "run")} | ENDLESS_RUN | EVERY_POLICY_GOOD,
    )
    stats = client.collect(contract.LEARNER_STATS, lambda m: update_stats_from_event(decode_events(m)[0]))
    client.wait_for(lambda: any(s.saved_anchor for s in list(stats)), 60, "a saved anchor candidate")

    listing = client.call_trigger(contract.ANCHORS_LIST_SERVICE)
    anchors = json.loads(listing.message)
    assert listing.success and anchors and anchors[0]["task"] == "vanilla" and not anchors[0]["pinned"]

    saved = client.call_trigger(contract.ANCHORS_SAVE_SERVICE)
    assert saved.success and "saved" in saved.message

    params = AsyncParameterClient(client.node, contract.LEARNER_NODE.name)
    assert params.wait_for_services(timeout_sec=10)

    def set_pin(value: str):
        future = params.set_parameters([Parameter(contract.ANCHOR_PIN_PARAMETER, value=value)])
        client.wait_for(future.done, 10, "set_parameters")
        return future.result().results[0]

    assert set_pin(anchors[0]["id"]).successful
    pinned = [
        a for a in json.loads(client.call_trigger(contract.ANCHORS_LIST_SERVICE).message) if a["pinned"]
    ]
    assert [a["id"] for a in pinned] == [anchors[0]["id"]]
    refused = set_pin("no-such-anchor")
    assert not refused.successful and "no-such-anchor" in refused.reason
    unpin = client.call_trigger(contract.ANCHORS_UNPIN_SERVICE)
    assert unpin.success
    assert not any(
        a["pinned"] for a in json.loads(client.call_trigger(contract.ANCHORS_LIST_SERVICE).message)
    )


def test_killed_learner_resumes_from_its_checkpoint(start_node, client, tmp_path):
    out = tmp_path / "run"
    params = {"out_dir": str(out)} | ENDLESS_RUN | EVERY_POLICY_GOOD
    start_node("dpa_sim.sim_node", {"num_envs": 2, "max_episode_steps": 20})
    learner = start_node("dpa_learner.learner_node", params)
    metrics = out / "metrics.jsonl"

    def updates():  # whole lines only: the learner may be writing one as we read
        return read_metrics(metrics)

    client.wait_for(lambda: len(updates()) >= 3 and any(r.saved_anchor for r in updates()), 60, "3 updates")
    learner.proc.kill()  # SIGKILL: no clean shutdown
    learner.proc.wait()
    done = updates()
    anchors_before = json.loads((out / "anchors" / "index.json").read_text())

    again = start_node("dpa_learner.learner_node", params, name="learner_again")
    client.wait_for(lambda: len(updates()) >= len(done) + 2, 60, "updates after the restart")
    assert "resumed from" in again.log_tail(50)
    # the run goes on from the last checkpoint (taken right after the last update logged, or the
    # one before it if the kill fell between the two writes)
    resumed, last = updates()[len(done)], done[-1]
    assert resumed.update in (last.update, last.update + 1)
    assert resumed.env_steps >= last.env_steps
    # the anchor store is intact: its best anchor is still there
    best_before = max(anchors_before["anchors"], key=lambda e: e["score"])["id"]
    assert best_before in {
        e["id"] for e in json.loads((out / "anchors" / "index.json").read_text())["anchors"]
    }


def test_unsupervised_learner_follows_the_detector_events_of_its_method(start_node, client, tmp_path):
    from dpa_msgs_py.event_codec import encode_events, task_change_event
    from dpa_msgs_py.records import TaskChange

    start_node("dpa_sim.sim_node", {"num_envs": 2, "max_episode_steps": 20})
    start_node(
        "dpa_learner.learner_node",
        {"out_dir": str(tmp_path / "run"), "task_source": "detector", "detector_method": "dynamics"}
        | ENDLESS_RUN,
    )
    stats = client.collect(contract.LEARNER_STATS, lambda m: update_stats_from_event(decode_events(m)[0]))
    client.wait_for(lambda: stats, 60, "a first PPO update")
    assert stats[-1].task == "task_0"  # not the sim's "vanilla": the learner is never told
    changes = client.publisher(contract.TASK_CHANGE)
    client.wait_for(lambda: changes.get_subscription_count() > 0, 20, "the learner's subscription")
    other = TaskChange("reward", 100, 50, "task_0", "task_7", 9.0, 8.0)  # another method's: ignored
    ours = TaskChange("dynamics", 100, 50, "task_0", "task_1", 20.0, 12.0)
    changes.publish(encode_events([task_change_event(other), task_change_event(ours)], "test"))
    client.wait_for(lambda: stats[-1].task == "task_1", 60, "updates on the detected task")
    assert "task_7" not in {s.task for s in list(stats)}
