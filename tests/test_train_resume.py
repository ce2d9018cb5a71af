"""`dpa train --resume`: a run killed with SIGKILL goes on from its checkpoint with the numbers
it would have had, and bad output folders are refused without losing anything. Also
`--record-stream`, whose test shares the detector-following run."""

import json
import random
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml

from dpa_learner.anchor_store import INDEX_FILE
from dpa_msgs_py import contract
from dpa_runtime.run_status import this_machine

pytestmark = pytest.mark.slow  # every test trains (`dpa train`)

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
# TINY run eager, for the tests whose subject is not the compiled update (the first one's):
# each process would build its graphs, seconds of CPU each.
TINY_EAGER = yaml.safe_load(yaml.safe_dump(TINY))
TINY_EAGER["dpa_learner"]["ros__parameters"]["ppo"]["update_backend"] = "eager"


def dpa(*args):
    return subprocess.run(["dpa", *args], capture_output=True, text=True, timeout=300)


def rows(path):
    untimed = (json.loads(line) for line in path.read_text().splitlines())
    return [{k: v for k, v in r.items() if k not in ("env_steps_per_s", "wall_s")} for r in untimed]


def anchors(run):
    index = json.loads((run / "anchors" / INDEX_FILE).read_text())
    return [(e["id"], e["env_steps"], e["score"]) for e in index["anchors"]]


def kill_after_update(train: list[str], run, update: int) -> None:
    """Start `train` into `run` and SIGKILL it once it has logged `update` updates."""
    proc = subprocess.Popen([*train, str(run)], stderr=subprocess.DEVNULL)
    metrics = run / contract.METRICS_FILE
    while proc.poll() is None and (not metrics.exists() or metrics.read_text().count("\n") < update):
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL, f"the run ended before update {update}"


def test_a_run_killed_at_a_random_update_resumes_to_the_same_numbers(tmp_path):
    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump(TINY))
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    train = ["dpa", "train", "--config", str(config), "--quiet", "--out"]
    subprocess.run([*train, str(whole)], check=True, timeout=300, capture_output=True)
    kill_after = random.Random().randrange(3, 22)  # of 24 updates
    kill_after_update(train, cut, kill_after)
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
    assert status["machines"] == [this_machine()]  # resumed on the same machine: named once
    assert not (cut / contract.RUN_CHECKPOINT_FILE).exists()

    again = dpa("train", "--config", str(config), "--out", str(cut), "--resume", "--quiet")
    assert again.returncode == 0 and "nothing to resume" in again.stderr


def test_ctrl_c_stops_a_run_without_a_traceback_and_says_how_to_go_on(tmp_path):
    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump(TINY_EAGER))
    run = tmp_path / "run"
    proc = subprocess.Popen(
        ["dpa", "train", "--config", str(config), "--out", str(run), "--quiet"],
        stderr=subprocess.PIPE,
        text=True,
    )
    while proc.poll() is None and not (run / contract.RUN_CHECKPOINT_FILE).exists():
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert f"go on with: dpa train --config {config} --out {run} --resume" in stderr
    assert json.loads((run / contract.RUN_FILE).read_text())["state"] == "running"


def test_an_out_of_another_experiment_or_no_run_is_refused_and_kept(tmp_path):
    config = tmp_path / "tiny.yaml"
    short = yaml.safe_load(yaml.safe_dump(TINY_EAGER))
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


# Following the dynamics detector (scaled down further than in its unit tests): warm-up and
# calibration take 10k env-steps, the body switches at 12,288 (to longlegs: with these short
# warm-ups the learning policy's drift hides bigleg), the run ends 4k later.
FOLLOWING = {
    "dpa_sim": {
        "ros__parameters": {"num_envs": 16, "switch_every": 12_288, "tasks": ["vanilla", "longlegs"]}
    },
    "dpa_learner": {
        "ros__parameters": {
            "total_env_steps": 16_384,  # 16 updates of 16 x 64
            "eval_every": 0,  # no evaluation: what is tested is the detector's state
            "task_source": "detector",
            "checkpoint_every_s": 0.0,
            # eager: the detector's state is tested here, the compiled resume by the test above
            "ppo": {"num_steps": 64, "num_minibatches": 2, "update_epochs": 1, "update_backend": "eager"},
        }
    },
    "dpa_detector": {
        "ros__parameters": {
            "dynamics": {
                "hidden_size": 64,
                "warmup_steps": 8_000,
                "warmup_train_every": 4,
                "calibration_steps": 2_048,
                "confirm_steps": 1_024,
            }
        }
    },
}


def changes(run):
    return [json.loads(line) for line in (run / contract.TASK_CHANGES_FILE).read_text().splitlines()]


def following(tmp_path, repo_root):
    doc = yaml.safe_load(yaml.safe_dump(FOLLOWING))
    doc["dpa_sim"]["ros__parameters"]["morphology_file"] = str(repo_root / "config" / "morphologies.yaml")
    return doc


@pytest.fixture(scope="module")
def followed(tmp_path_factory):
    """One whole detector-following run, its step stream recorded: (config, run, stream)."""
    tmp = tmp_path_factory.mktemp("following")
    config = tmp / "following.yaml"
    config.write_text(yaml.safe_dump(following(tmp, Path(__file__).resolve().parents[1])))
    run, stream = tmp / "whole", tmp / "stream"
    done = dpa("train", "--config", str(config), "--quiet", "--out", str(run), "--record-stream", str(stream))
    assert done.returncode == 0, done.stderr
    return config, run, stream


def test_a_run_that_follows_the_detector_resumes_with_the_detectors_state(tmp_path, followed):
    """Killed after the detector's warm-up, before the switch: without the detector's state
    the resumed run would warm a new model up through the switch and miss it. (The whole
    run recorded its stream, the killed one did not: recording leaves the numbers too.)"""
    config, whole, _ = followed
    cut = tmp_path / "cut"
    train = ["dpa", "train", "--config", str(config), "--quiet", "--out"]
    (change,) = changes(whole)
    assert (change["from_task"], change["to_task"]) == ("task_0", "task_1")
    assert 12_288 < change["env_steps"] <= 12_288 + 5_000

    kill_after = random.Random().randrange(10, 12)  # of 16 updates: testing, before the switch
    kill_after_update(train, cut, kill_after)
    resumed = dpa("train", "--config", str(config), "--out", str(cut), "--resume", "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert rows(cut / contract.METRICS_FILE) == rows(whole / contract.METRICS_FILE), (
        f"killed after {kill_after}"
    )
    assert changes(cut) == changes(whole)
    assert {r["task"] for r in rows(cut / contract.METRICS_FILE)} == {"task_0", "task_1"}
    # What the detector concluded from each alarm, and why: the same rows, the change among them.
    alarms = rows(whole / contract.ALARMS_FILE)
    assert rows(cut / contract.ALARMS_FILE) == alarms
    assert [(a["env_steps"], a["to_task"]) for a in alarms if a["outcome"] != "false alarm"] == [
        (change["env_steps"], "task_1")
    ]
    assert set(alarms[-1]["misfits"]) == {"task_0"}  # the one model there was, judged on the window


def test_a_run_that_follows_a_detector_without_a_checkpoint_is_not_resumed(tmp_path, repo_root):
    doc = following(tmp_path, repo_root)
    doc["dpa_learner"]["ros__parameters"].update(total_env_steps=2048, detector_method="reward")
    doc["dpa_detector"] = {"ros__parameters": {"methods": ["reward"]}}
    config = tmp_path / "reward.yaml"
    config.write_text(yaml.safe_dump(doc))
    run = tmp_path / "run"
    kill_after_update(["dpa", "train", "--config", str(config), "--quiet", "--out"], run, 1)  # of 2
    refused = dpa("train", "--config", str(config), "--out", str(run), "--resume", "--quiet")
    assert refused.returncode == 2 and "only the dynamics detector's state is checkpointed" in refused.stderr


def test_a_second_dpa_train_on_a_folder_in_use_is_refused_and_the_first_run_goes_on(tmp_path):
    doc = yaml.safe_load(yaml.safe_dump(TINY_EAGER))
    doc["dpa_learner"]["ros__parameters"]["total_env_steps"] = 10_000_000  # still running when asked
    config = tmp_path / "long.yaml"
    config.write_text(yaml.safe_dump(doc))
    run = tmp_path / "run"
    first = subprocess.Popen(
        ["dpa", "train", "--config", str(config), "--quiet", "--out", str(run)], stderr=subprocess.DEVNULL
    )
    try:
        metrics = run / contract.METRICS_FILE
        deadline = time.monotonic() + 120
        while not metrics.exists() or not metrics.read_text().count("\n"):
            assert first.poll() is None and time.monotonic() < deadline, "the first run logged no update"
            time.sleep(0.1)
        for again in ([], ["--resume"]):  # starting over would delete its logs; going on, interleave them
            second = dpa("train", "--config", str(config), "--quiet", "--out", str(run), *again)
            assert second.returncode == 2, second.stderr
            assert f"{run} is in use by another run (pid {first.pid})" in second.stderr
        logged, deadline = metrics.read_text().count("\n"), time.monotonic() + 120
        while (rows_now := metrics.read_text().count("\n")) <= logged:  # until it logs on
            assert rows_now == logged, "the first run's log lost rows"
            assert first.poll() is None and time.monotonic() < deadline, "the first run stopped logging"
            time.sleep(0.1)
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()


def test_a_recorded_stream_replays_to_the_runs_own_task_changes(followed):
    """`--record-stream` saves what the detector read: a fresh detector fed the saved stream
    reports the very changes the run logged. (That the run's numbers are those without
    recording: the resume test above compares this run with one that did not record.)"""
    from dpa_detector.config import load_detector_config
    from dpa_detector.detection_session import make_detector
    from dpa_detector.recorded_stream import read_stream

    config, run, stream = followed
    metrics = rows(run / contract.METRICS_FILE)
    batches = list(read_stream(stream))
    assert batches[-1].env_steps == metrics[-1]["env_steps"]  # the whole run, in order
    assert [b.step_id for b in batches] == sorted({b.step_id for b in batches})
    switch = next(b.env_steps for b in batches if b.task == "longlegs")  # the sim's true task
    assert {b.task for b in batches if b.env_steps < switch} == {"vanilla"} and switch == 12_288
    detector = make_detector("dynamics", load_detector_config(config))
    replayed = [
        {"from_task": c.from_task, "to_task": c.to_task, "env_steps": c.env_steps}
        for batch in batches
        for c in detector.observe(batch)
    ]
    logged = changes(run)
    assert replayed == [{k: c[k] for k in ("from_task", "to_task", "env_steps")} for c in logged]
    assert len(replayed) == 1


def test_record_stream_refuses_a_resume_and_a_folder_that_exists(tmp_path):
    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump(TINY))
    out, stream = ["--out", str(tmp_path / "r")], ["--record-stream", str(tmp_path / "s")]
    resume = dpa("train", "--config", str(config), *out, "--resume", *stream)
    assert resume.returncode == 2 and "--record-stream" in resume.stderr
    (tmp_path / "taken").mkdir()
    taken = dpa("train", "--config", str(config), *out, "--quiet", "--record-stream", str(tmp_path / "taken"))
    assert taken.returncode == 2 and "exists" in taken.stderr
    assert not (tmp_path / "r").exists() and not list((tmp_path / "taken").iterdir())
