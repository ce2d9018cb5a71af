"""`dpa train --resume`: a run killed with SIGKILL goes on from its checkpoint with the numbers
it would have had, and bad output folders are refused without losing anything."""

import json
import random
import signal
import subprocess
import time

import yaml

from dpa_learner.anchor_store import INDEX_FILE
from dpa_msgs_py import contract

# 8 envs, a switch every 2,000 env-steps, an evaluation every 1,024, every policy good enough
# to be an anchor, at most two a task (so anchors are dropped), and the adaptive lambda.
TINY = {
    "dpa_sim": {"ros__parameters": {"num_envs": 8, "max_episode_steps": 100, "switch_every": 2000}},
    "dpa_learner": {
        "ros__parameters": {
            "total_env_steps": 6144,
            "eval_every": 1024,
            "checkpoint_every_s": 0.0,  # after every update
            "ppo": {"num_steps": 32, "num_minibatches": 4, "update_epochs": 2, "init_log_std": -1.0},
            "anchor": {
                "lam": 1.0,
                "schedule": "kl_target",
                "kl_target": 0.001,
                "tau": [-1.0e9, -1.0e9],
                "good_window": 2,
                "max_per_task": 2,
            },
        }
    },
    "dpa_evaluator": {"ros__parameters": {"eval_episodes": 2}},
}


def dpa(*args):
    return subprocess.run(["dpa", *args], capture_output=True, text=True, timeout=300)


def rows(path):
    untimed = (json.loads(line) for line in path.read_text().splitlines())
    return [{k: v for k, v in r.items() if k not in ("env_steps_per_s", "wall_s")} for r in untimed]


def anchors(run):
    index = json.loads((run / "anchors" / INDEX_FILE).read_text())
    return [(e["id"], e["env_steps"], e["score"]) for e in index["anchors"]]


def test_a_run_killed_at_a_random_update_resumes_to_the_same_numbers(tmp_path):
    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump(TINY))
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    train = ["dpa", "train", "--config", str(config), "--quiet", "--out"]
    subprocess.run([*train, str(whole)], check=True, timeout=300, capture_output=True)
    kill_after = random.Random().randrange(3, 22)  # of 24 updates
    proc = subprocess.Popen([*train, str(cut)], stderr=subprocess.DEVNULL)
    metrics = cut / contract.METRICS_FILE
    while proc.poll() is None and (not metrics.exists() or metrics.read_text().count("\n") < kill_after):
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL, f"the run ended before update {kill_after}"
    assert json.loads((cut / contract.RUN_FILE).read_text())["state"] == "running"

    resumed = dpa("train", "--config", str(config), "--out", str(cut), "--resume", "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert "resuming" in resumed.stderr
    assert rows(cut / contract.METRICS_FILE) == rows(whole / contract.METRICS_FILE), (
        f"killed after {kill_after}"
    )
    assert rows(cut / contract.EVAL_FILE) == rows(whole / contract.EVAL_FILE)
    assert anchors(cut) == anchors(whole) and len(anchors(whole)) == 4
    status = json.loads((cut / contract.RUN_FILE).read_text())
    assert (status["state"], status["env_steps"], status["resumes"]) == ("finished", 6144, 1)
    assert not (cut / contract.RUN_CHECKPOINT_FILE).exists()

    again = dpa("train", "--config", str(config), "--out", str(cut), "--resume", "--quiet")
    assert again.returncode == 0 and "nothing to resume" in again.stderr


def test_an_out_of_another_experiment_or_no_run_is_refused_and_kept(tmp_path):
    config = tmp_path / "tiny.yaml"
    short = yaml.safe_load(yaml.safe_dump(TINY))
    short["dpa_learner"]["ros__parameters"]["total_env_steps"] = 512
    config.write_text(yaml.safe_dump(short))
    run = tmp_path / "run"
    assert dpa("train", "--config", str(config), "--out", str(run), "--quiet").returncode == 0
    before = (run / contract.METRICS_FILE).read_bytes()

    other = dpa("train", "--config", str(config), "--seed", "5", "--out", str(run), "--quiet")
    assert other.returncode == 2 and "another experiment" in other.stderr
    assert (run / contract.METRICS_FILE).read_bytes() == before

    (tmp_path / "empty").mkdir()
    nothing = dpa("train", "--config", str(config), "--out", str(tmp_path / "empty"), "--resume")
    assert nothing.returncode == 2 and "no run to resume" in nothing.stderr
    assert dpa("train", "--ros", "--resume", "--out", str(run)).returncode == 2
