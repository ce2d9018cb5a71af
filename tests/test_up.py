"""`dpa up`, `dpa sweep` and `dpa events` as a user runs them: real processes, real bags."""

import json
import subprocess
import sys
import time

import yaml

from dpa_bringup.node_process import isolated_env
from dpa_msgs_py import contract
from dpa_msgs_py.event_codec import encode_events, task_change_event
from dpa_msgs_py.records import TaskChange

TINY = {
    "dpa_up": {"ros__parameters": {"timeout_s": 240.0}},
    # 16 envs a batch: the same env-steps in a quarter of the lockstep round trips of 4 envs.
    "dpa_sim": {"ros__parameters": {"num_envs": 16, "switch_every": 4096, "max_episode_steps": 256}},
    "dpa_learner": {
        "ros__parameters": {
            "total_env_steps": 12288,
            "ppo": {"num_steps": 64, "update_epochs": 1, "num_minibatches": 4},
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


def test_dpa_up_reports_a_dead_node_with_its_log_and_stops_the_rest(tmp_path):
    doc = yaml.safe_load(yaml.safe_dump(TINY))
    doc["dpa_learner"]["ros__parameters"]["total_env_steps"] = 10_000_000
    proc = subprocess.Popen(
        ["dpa", "up", "--config", str(write_config(tmp_path, doc)), "--out", str(tmp_path / "run")],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    deadline = time.monotonic() + 60
    while not list((tmp_path / "run" / "learner").glob("metrics.jsonl")) and time.monotonic() < deadline:
        time.sleep(0.5)
    pids = subprocess.run(
        ["pgrep", "-f", f"dpa_sim.sim_node --ros-args --params-file {tmp_path}"],
        capture_output=True,
        text=True,
    ).stdout.split()
    assert pids, "sim_node of the run not found"
    subprocess.run(["kill", "-9", *pids])
    output, _ = proc.communicate(timeout=120)
    assert proc.returncode == 1
    assert "a node died: sim_node exited with code -9" in output
    assert "learner_node (" in output.split("stopped: ")[1]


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


def test_dpa_sweep_runs_each_setting_and_summarises_across_seeds(tmp_path):
    doc = yaml.safe_load(yaml.safe_dump(TINY))
    doc["dpa_learner"]["ros__parameters"]["total_env_steps"] = 4096  # one block: what a sweep summarises
    # What the sweep adds is the runs and their summary: each run without the detector and the
    # evaluator (dpa up's own test runs them) starts two processes fewer on the two cores.
    doc["dpa_learner"]["ros__parameters"]["eval_every"] = 0
    doc["dpa_up"]["ros__parameters"]["detector"] = False
    doc["dpa_sweep"] = {"ros__parameters": {"seeds": [1, 2], "lambdas": [0.0, 1.0]}}
    out = tmp_path / "sweep"
    result = dpa(
        "sweep",
        "--config",
        str(write_config(tmp_path, doc)),
        "--out",
        str(out),
        "--lambdas",
        "1.0",
        timeout=600,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads((out / "sweep.json").read_text())
    assert list(summary["settings"]) == ["lam-1"]  # the flag overrides the file's lambdas
    setting = summary["settings"]["lam-1"]
    assert setting["runs"] == 2 and [r["name"] for r in setting["runs_summary"]] == ["seed-1", "seed-2"]
    first_block = setting["across_runs"]["blocks"][0]
    assert first_block["task"] == "vanilla" and first_block["metrics"]["episodes"]["runs"] == 2
    derived = yaml.safe_load((out / "lam-1" / "seed-2.yaml").read_text())
    assert derived["dpa_learner"]["ros__parameters"]["ppo"]["seed"] == 2
    assert derived["dpa_learner"]["ros__parameters"]["anchor"]["lam"] == 1.0
    assert "lam-1" in (out / "sweep.md").read_text()


def test_bad_evaluation_settings_are_refused_before_any_node_starts(tmp_path):
    for section, params, reason in (
        ("dpa_evaluator", {"eval_episodes": 0}, "eval_episodes must be >= 1"),
        ("dpa_learner", {"eval_every": -5}, "eval_every and eval_wait_s must be >= 0"),
        ("dpa_sim", {"tasks": ["vanilla", "dragon"], "initial_task": "vanilla"}, "unknown task"),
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
