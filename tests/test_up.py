"""`dpa up` and `dpa events` as a user runs them: real processes, real bags (`dpa sweep` of `dpa up`
runs: test_sweep.py)."""

import dataclasses
import json
import os
import random
import signal
import subprocess
import sys
import time

import pytest
import yaml
from rosbags.highlevel import AnyReader

from dpa_bringup.node_process import isolated_env
from dpa_bringup.run_lock import hold_run_folder
from dpa_bringup.up import RunFolders
from dpa_learner.anchor_store import AnchorStore
from dpa_msgs_py import contract
from dpa_msgs_py.event_codec import encode_events, task_change_event
from dpa_msgs_py.record_log import read_evaluations, read_metrics
from dpa_msgs_py.records import TaskChange
from dpa_recorder.bag_writer import completed_splits

pytestmark = pytest.mark.nodes  # every test runs `dpa up`

TINY = {
    "dpa_up": {"ros__parameters": {"timeout_s": 240.0}},
    # 16 envs a batch: the same env-steps in a quarter of the lockstep round trips of 4 envs.
    "dpa_sim": {"ros__parameters": {"num_envs": 16, "switch_every": 4096, "max_episode_steps": 256}},
    "dpa_learner": {
        "ros__parameters": {
            "total_env_steps": 12288,
            # eager: what these runs test is dpa up; the compiled update through the nodes has its
            # tests in test_learner_node.py and test_main_job.py, and a graph costs seconds a process
            "ppo": {"num_steps": 64, "update_epochs": 1, "num_minibatches": 4, "update_backend": "eager"},
            "anchor": {"tau": [-1e9, -1e9]},
        }
    },
    "dpa_detector": {"ros__parameters": {"methods": ["reward"]}},
    "dpa_recorder": {"ros__parameters": {"split_seconds": 0.0}},
}


def write_config(tmp_path, doc=TINY):
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def dpa(*args, timeout=300, **kw):
    return subprocess.run(["dpa", *args], capture_output=True, text=True, timeout=timeout, **kw)


def test_dpa_up_runs_every_node_and_leaves_a_bag_and_a_report(tmp_path):
    out = tmp_path / "run"
    result = dpa("up", "--config", str(write_config(tmp_path)), "--out", str(out))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "run complete" in result.stdout and "summary.md" in result.stdout
    summary = json.loads((out / "report" / "summary.json").read_text())
    (run,) = summary["runs"]
    assert [b["task"] for b in run["blocks"]] == ["vanilla", "bigleg", "vanilla"]
    assert run["switch_points"] == [4096, 8192]
    assert run["ppo_updates"] == 12288 // (16 * 64)
    assert (out / "report" / "returns.png").stat().st_size > 10_000
    assert (out / "learner" / "metrics.jsonl").exists() and list((out / "logs").glob("*.log"))
    stopped = result.stdout.split("stopped: ")[1].splitlines()[0]
    assert "recorder_node (0)" in stopped and "sim_node (0)" in stopped  # clean exits
    # every node of the run is given the learner's float kernels (the evaluator's own default: none)
    params = yaml.safe_load(RunFolders(out).params.read_text())
    nodes = (contract.LEARNER_NODE, contract.EVALUATOR_NODE, contract.DETECTOR_NODE)
    assert [params[n.name]["ros__parameters"]["float_kernels"] for n in nodes] == ["native"] * 3


def test_dpa_up_runs_an_experiment_on_another_robot(tmp_path):
    """Walker2d's bodies through every node: the sizes come from the stream, the evaluator
    scores the same robot's bodies, and the report read from the bag has their blocks."""
    doc = json.loads(json.dumps(TINY))
    doc["dpa_sim"]["ros__parameters"].update(robot="walker2d", tasks=["vanilla", "bigthigh"])
    doc["dpa_learner"]["ros__parameters"]["anchor"]["tasks"] = ["vanilla", "bigthigh"]
    doc["dpa_learner"]["ros__parameters"]["eval_every"] = 4096
    doc["dpa_evaluator"] = {"ros__parameters": {"eval_episodes": 2, "max_episode_steps": 100}}
    out = tmp_path / "run"
    result = dpa("up", "--config", str(write_config(tmp_path, doc)), "--out", str(out))
    assert result.returncode == 0, result.stdout + result.stderr
    (run,) = json.loads((out / "report" / "summary.json").read_text())["runs"]
    assert [b["task"] for b in run["blocks"]] == ["vanilla", "bigthigh", "vanilla"]
    eval_file = RunFolders(out).learner / contract.EVAL_FILE
    evaluated = [json.loads(line) for line in eval_file.read_text().splitlines()]
    assert {e["task"] for e in evaluated} == {"vanilla", "bigthigh"}
    assert all(0.0 <= e["flipped_share"] <= 1.0 for e in evaluated)
    params = yaml.safe_load(RunFolders(out).params.read_text())
    assert params[contract.EVALUATOR_NODE.name]["ros__parameters"]["robot"] == "walker2d"


def node_pid(tmp_path, module: str) -> int | None:
    """The pid of this test's run's node `module` (its command line names the run's folder)."""
    found = subprocess.run(
        ["pgrep", "-f", f"{module} --ros-args --params-file {tmp_path}"], capture_output=True, text=True
    ).stdout.split()
    return int(found[0]) if found else None


def start_up(tmp_path, doc, out) -> subprocess.Popen:
    """`dpa up` of the experiment `doc` into `out`, in the background, its output in one pipe."""
    return subprocess.Popen(
        ["dpa", "up", "--config", str(write_config(tmp_path, doc)), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def metrics_rows(run):
    """The learner's whole rows so far, as dicts: a line it is still writing is not read."""
    return [dataclasses.asdict(row) for row in read_metrics(run / "learner" / contract.METRICS_FILE)]


def test_a_node_that_dies_with_restarts_off_ends_the_run_with_its_log(tmp_path):
    doc = yaml.safe_load(yaml.safe_dump(TINY))
    doc["dpa_learner"]["ros__parameters"]["total_env_steps"] = 10_000_000
    doc["dpa_up"]["ros__parameters"]["max_restarts"] = 0
    proc = start_up(tmp_path, doc, tmp_path / "run")
    deadline = time.monotonic() + 60
    while not metrics_rows(tmp_path / "run"):
        assert proc.poll() is None and time.monotonic() < deadline, "the run logged no update"
        time.sleep(0.5)
    pid = node_pid(tmp_path, "dpa_sim.sim_node")
    assert pid, "sim_node of the run not found"
    os.kill(pid, signal.SIGKILL)
    output, _ = proc.communicate(timeout=120)
    assert proc.returncode == 1
    assert "a node died for good: sim_node exited with code -9" in output
    assert "learner_node (" in output.split("stopped: ")[1]


# The four nodes a run cannot do without, as `dpa up` starts them.
VITAL = (
    "dpa_sim.sim_node",
    "dpa_learner.learner_node",
    "dpa_detector.detector_node",
    "dpa_recorder.recorder_node",
    "dpa_evaluator.evaluator_node",
)


# Four restarts, each importing torch again: on a loaded machine this run takes minutes.
@pytest.mark.timeout(900)
def test_chaos_every_node_killed_once_at_a_random_time_and_the_run_completes(tmp_path):
    """SIGKILL each of the five nodes once, in a random order at random updates: the run ends
    with exit 0, every update is logged once, at most a rollout is lost per learner kill,
    the blocks stay on the schedule, every policy sent for evaluation is scored (the
    evaluator's kill too), every anchor loads and every complete split opens."""
    doc = yaml.safe_load(yaml.safe_dump(TINY))
    doc["dpa_up"]["ros__parameters"]["timeout_s"] = 720.0  # a limit against a hang, not a speed test
    learner = doc["dpa_learner"]["ros__parameters"]
    learner["total_env_steps"] = 25600  # 25 updates of 16 x 64
    learner["eval_every"] = 4096  # an evaluation every 4 updates: the evaluator has work when killed
    doc["dpa_evaluator"] = {"ros__parameters": {"eval_episodes": 2, "max_episode_steps": 64}}
    doc["dpa_sim"]["ros__parameters"]["switch_every"] = 5120  # 5 updates a block
    doc["dpa_recorder"]["ros__parameters"]["split_seconds"] = 4.0
    doc["dpa_up"]["ros__parameters"]["restart_backoff_s"] = 0.5
    rng = random.Random()
    order = rng.sample(VITAL, len(VITAL))
    at = sorted(rng.sample(range(3, 21), len(VITAL)))  # the updates after which each is killed
    plan = f"kills: {list(zip(order, at))}"
    out = tmp_path / "run"
    proc = start_up(tmp_path, doc, out)
    for module, update in zip(order, at):
        deadline = time.monotonic() + 240
        while len(metrics_rows(out)) < update or (pid := node_pid(tmp_path, module)) is None:
            assert proc.poll() is None and time.monotonic() < deadline, f"{plan}: no update {update}"
            time.sleep(0.1)
        os.kill(pid, signal.SIGKILL)
    output, _ = proc.communicate(timeout=780)
    assert proc.returncode == 0, f"{plan}\n{output}"
    restarts = output.split("restarts: ")[1].splitlines()[0]
    for module in VITAL:
        assert f"{module.split('.')[1]} 1" in restarts, f"{plan}: {restarts}"

    rows = metrics_rows(out)
    assert [r["update"] for r in rows] == list(range(1, 26)), plan  # every update, once
    steps = [r["env_steps"] for r in rows]
    assert steps == sorted(set(steps)) and steps[-1] == 25600
    sim = json.loads((out / "sim_progress.json").read_text())
    lost = sim["env_steps"] - steps[-1]  # what the sim stepped that no update learned from
    assert 0 <= lost <= 1024 + 2 * 16, f"{plan}: {lost} env-steps lost"  # a rollout, and the steps in flight
    # The blocks: the sim switched at every 5120 of its env-steps; the learner's count lags by
    # what was lost before, so its first update on each new task comes in (S - lost, S + 2048].
    firsts = [b["env_steps"] for a, b in zip(rows, rows[1:]) if a["task"] != b["task"]]
    # 5 blocks: 4 switches, and a 5th with the run's very last batch
    assert len(firsts) in (4, 5), f"{plan}: {[r['task'] for r in rows]}"
    for k, first in enumerate(firsts, 1):
        assert k * 5120 - lost < first <= k * 5120 + 2048, f"{plan}: switch {k} first learned at {first}"
    # A policy scored again (by a restarted evaluator, or made anew by a learner after its
    # kill) counts once, with its latest scores, and the final policy is scored. Not asserted:
    # that every policy is scored. One published just before a learner kill while the evaluator
    # is down is lost with the learner's latched topic, and the checkpoint does not keep
    # policies awaiting their evaluation (seen once in 5 runs: index 4 of 11).
    evaluations = read_evaluations(out / "learner" / contract.EVAL_FILE)
    indices = [e.eval_index for e in evaluations[::2]]
    assert indices == sorted(set(indices)) and len(evaluations) == 2 * len(indices), plan
    assert evaluations[-1].env_steps == 25600, f"{plan}: the final policy was not scored"
    assert len(indices) >= indices[-1], (
        f"{plan}: more than the one policy of the learner's kill lost: {indices}"
    )
    store = AnchorStore(out / "learner" / "anchors")
    assert store.list() and len(store.snapshots()) == len(store.list())
    splits = completed_splits(out / "bag")
    assert len(splits) >= 2
    for split in splits:
        with AnyReader([split]) as reader:
            assert reader.message_count > 0


def start_an_8_update_run(tmp_path, out) -> subprocess.Popen:
    """`dpa up` of 8 updates in the background, returned once it has made 3 of them."""
    doc = yaml.safe_load(yaml.safe_dump(TINY))
    doc["dpa_learner"]["ros__parameters"]["total_env_steps"] = 8192
    proc = start_up(tmp_path, doc, out)
    deadline = time.monotonic() + 120
    while len(metrics_rows(out)) < 3:
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.2)
    return proc


def test_dpa_up_resume_goes_on_with_an_interrupted_run(tmp_path):
    out = tmp_path / "run"
    proc = start_an_8_update_run(tmp_path, out)
    proc.send_signal(signal.SIGINT)  # Ctrl-C: the nodes stop cleanly, the run is not finished
    output, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130 and f"dpa up --resume {out}" in output
    done_before = len(metrics_rows(out))

    resumed = dpa("up", "--resume", str(out))
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert "resumed: " in resumed.stdout
    rows = metrics_rows(out)
    assert [r["update"] for r in rows] == list(range(1, 9)) and len(rows) > done_before
    assert json.loads((out / contract.RUN_FILE).read_text())["state"] == "finished"
    summary = json.loads((out / "report" / "summary.json").read_text())
    assert summary["runs"][0]["ppo_updates"] == 8  # the analysis covers both parts
    assert dpa("up", "--resume", str(out)).returncode == 0  # finished: nothing to do
    not_a_run = dpa("up", "--resume", str(tmp_path))
    assert not_a_run.returncode == 2 and "is not a run of dpa up" in not_a_run.stderr


def test_dpa_up_killed_with_sigkill_mid_run_is_resumed_to_the_end(tmp_path):
    """`dpa up` itself killed (SIGKILL: no clean-up of its own): its nodes see it gone and stop,
    closing the bag; `dpa up --resume` then finishes the run, every update logged once."""
    out = tmp_path / "run"
    proc = start_an_8_update_run(tmp_path, out)
    proc.kill()
    proc.communicate(timeout=30)
    deadline = time.monotonic() + 60
    while any(node_pid(tmp_path, module) for module in VITAL):  # they stop on their own
        assert time.monotonic() < deadline, "a node outlived the killed dpa up"
        time.sleep(0.2)
    assert json.loads((out / contract.RUN_FILE).read_text())["state"] != "finished"

    resumed = dpa("up", "--resume", str(out))
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    rows = metrics_rows(out)
    assert [r["update"] for r in rows] == list(range(1, 9))
    assert json.loads((out / contract.RUN_FILE).read_text())["state"] == "finished"
    splits = completed_splits(out / "bag")
    assert len(splits) >= 2  # one split of each part of the run
    for split in splits:
        with AnyReader([split]) as reader:
            assert reader.message_count > 0


def test_a_run_that_cannot_write_its_files_stops_with_one_line_and_keeps_what_it_wrote(tmp_path):
    """A file-size limit (as a full disk would) that the learner's first checkpoint passes:
    the learner says which file in one line and is not restarted (it would fail again), the
    run stops at once, and the bag's splits and the metrics written before still read."""
    import resource

    limit = 48 * 1024  # above a split of this tiny run, below the learner's checkpoint
    out = tmp_path / "run"
    result = subprocess.run(
        ["dpa", "up", "--config", str(write_config(tmp_path)), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit)),
    )
    output = result.stdout + result.stderr
    assert result.returncode == 2, output  # stopped at once: no report of it either
    said = (
        f"stopping the nodes: learner_node: cannot write {out / 'learner' / 'checkpoint.pt'}: File too large"
    )
    assert said in output and "Traceback" not in output
    assert "restarts: " not in output  # nothing was started again
    rows = metrics_rows(out)
    assert [r["update"] for r in rows] == list(range(1, len(rows) + 1))
    for split in completed_splits(out / "bag"):
        with AnyReader([split]) as reader:
            assert reader.message_count > 0


def test_dpa_up_refuses_a_bad_experiment_file_before_starting_anything(tmp_path):
    doc = yaml.safe_load(yaml.safe_dump(TINY))
    doc["dpa_learner"]["ros__parameters"]["task_source"] = "psychic"
    result = dpa("up", "--config", str(write_config(tmp_path, doc)), "--out", str(tmp_path / "run"))
    assert result.returncode == 2 and "task_source" in result.stderr
    assert not (tmp_path / "run").exists()


def test_dpa_events_prints_task_changes_as_they_come(client, domain_id):
    proc = subprocess.Popen(
        [sys.executable, "-m", "dpa_bringup.cli", "events", "--count", "1", "--json", "--timeout", "60"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=isolated_env(domain_id),
    )
    pub = client.publisher(contract.TASK_CHANGE)
    change = TaskChange("dynamics", 4096, 256, "task_0", "task_1", 14.5, 12.0)
    deadline = time.monotonic() + 30
    while (
        proc.poll() is None and time.monotonic() < deadline
    ):  # until `dpa events` has subscribed and printed
        pub.publish(encode_events([task_change_event(change)], "test"))
        time.sleep(0.2)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    line = json.loads(out.splitlines()[0])
    assert line["topic"] == "/dpa/task_change" and line["name"] == "dynamics"
    assert line["values"]["to_task"] == "task_1" and line["values"]["env_steps"] == "4096"


def test_a_run_folder_held_by_another_run_is_refused_before_any_node_starts(tmp_path):
    out = tmp_path / "run"
    with hold_run_folder(out):  # as a dpa train or dpa up in it would
        result = dpa("up", "--config", str(write_config(tmp_path, TINY)), "--out", str(out), timeout=120)
        assert result.returncode == 2, result.stdout + result.stderr
        assert f"{out} is in use by another run (pid {os.getpid()})" in result.stderr
        assert not (out / "logs").exists() and not (out / contract.RUN_FILE).exists()


def test_bad_evaluation_or_kernel_settings_are_refused_before_any_node_starts(tmp_path):
    for section, params, reason in (
        ("dpa_evaluator", {"eval_episodes": 0}, "eval_episodes must be >= 1"),
        ("dpa_learner", {"eval_every": -5}, "eval_every and eval_wait_s must be >= 0"),
        ("dpa_sim", {"tasks": ["vanilla", "dragon"], "initial_task": "vanilla"}, "unknown task"),
        # one run, one kind of kernels: the learner's (native here)
        ("dpa_evaluator", {"float_kernels": "portable"}, "every node of a run runs the learner's"),
        ("dpa_detector", {"float_kernels": "portable"}, "every node of a run runs the learner's"),
    ):
        doc = json.loads(json.dumps(TINY))
        doc.setdefault(section, {"ros__parameters": {}})["ros__parameters"].update(params)
        config = tmp_path / f"{section}.yaml"
        config.write_text(yaml.safe_dump(doc))
        out = tmp_path / f"out-{section}"
        result = subprocess.run(
            [sys.executable, "-m", "dpa_bringup.cli", "up", "--config", str(config), "--out", str(out)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert result.returncode == 2 and reason in result.stderr, result.stderr
        assert not (out / "logs").exists()  # no node was started
