"""The `dpa` command as a user runs it."""

import subprocess

import pytest

from dpa_bringup.cli import main
from dpa_bringup.node_process import isolated_env
from dpa_msgs_py import contract
from dpa_msgs_py.batch_codec import decode_step

pytestmark = pytest.mark.nodes  # `dpa demo`, `dpa up`, ... start nodes


def dpa(*args, env=None, timeout=120):
    return subprocess.run(["dpa", *args], capture_output=True, text=True, timeout=timeout, env=env)


SUBCOMMANDS = (
    "run",
    "up",
    "demo",
    "sim",
    "task",
    "events",
    "train",
    "sweep",
    "progress",
    "archive",
    "recheck",
    "report",
    "analyse",
    "watch",
    "detect-eval",
    "bench",
)


def test_every_subcommand_is_listed_and_has_its_own_help(capsys):
    out = dpa("--help")  # the installed command, once
    assert out.returncode == 0
    listed = out.stdout.split("{", 1)[1].split("}", 1)[0].split(",")  # usage: dpa [-h] {run,up,...} ...
    assert listed == list(SUBCOMMANDS)
    for command in SUBCOMMANDS:  # in-process: each start of `dpa` imports torch (~6 s here)
        with pytest.raises(SystemExit) as exit_:
            main([command, "--help"])
        assert exit_.value.code == 0 and capsys.readouterr().out.startswith(f"usage: dpa {command} "), command


def test_dpa_task_switches_a_running_sim(start_node, client, domain_id):
    start_node("dpa_sim.sim_node", {"num_envs": 2})
    steps = client.collect(contract.STEP, decode_step)
    client.wait_for(lambda: steps, 20, "the sim")
    out = dpa("task", "bigleg", env=isolated_env(domain_id))
    assert out.returncode == 0 and "vanilla -> bigleg" in out.stdout
    client.wait_for(lambda: steps[-1].task == "bigleg", 20, "bigleg batches")


def test_dpa_task_without_a_sim_says_so(domain_id):
    out = dpa("task", "bigleg", "--timeout", "1", env=isolated_env(domain_id))
    assert out.returncode == 1 and "not available" in out.stderr
    bad = dpa("task", "Big Leg", env=isolated_env(domain_id))
    assert bad.returncode == 2 and "not valid" in bad.stderr


def test_dpa_demo_switches_once_and_reports(tmp_path):
    out = dpa("demo", timeout=180)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "switched vanilla -> bigleg" in out.stdout
    assert "task sequence seen on /dpa/task: ['vanilla', 'bigleg']" in out.stdout
    assert "sim_node stopped (exit code 0)" in out.stdout


def test_dpa_sim_passes_ros_args_to_the_node(client, domain_id):
    import signal

    steps = client.collect(contract.STEP, decode_step)
    proc = subprocess.Popen(
        ["dpa", "sim", "--ros-args", "-p", "num_envs:=3"],
        env=isolated_env(domain_id),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        client.wait_for(lambda: steps, 30, "a batch from `dpa sim`")
        assert steps[-1].num_envs == 3
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(10) == 0


def test_dpa_train_writes_one_metrics_row_per_update(repo_root, tmp_path):
    out = tmp_path / "run"
    result = dpa(
        "train",
        "--config",
        str(repo_root / "config" / "learner.yaml"),
        "--seed",
        "2",
        "--total-steps",
        "4096",
        "--switch-every",
        "2048",
        "--anchor-lambda",
        "0.5",
        "--anchor-tau=-1e9",
        "--out",
        str(out),
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    import json

    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["env_steps"] for r in rows] == [2048, 4096] and [r["task"] for r in rows] == [
        "vanilla",
        "bigleg",
    ]
    for key in ("episode_return_mean", "kl_anchor", "anchor_lambda", "env_steps_per_s"):
        assert all(key in r for r in rows)
    assert "4096/4096" in result.stderr  # the progress bar
    config = json.loads((out / "config.json").read_text())
    assert config["dpa_learner"]["anchor.lam"] == 0.5 and config["dpa_learner"]["anchor.tau"] == [-1e9, -1e9]
    assert config["dpa_sim"]["seed"] == 2 and config["dpa_learner"]["ppo.seed"] == 2


def test_dpa_train_refuses_bad_settings_clearly(tmp_path):
    bad = dpa("train", "--anchor-lambda=-1", "--out", str(tmp_path / "x"))
    assert bad.returncode == 2 and "lam must be >= 0" in bad.stderr
    missing = dpa("train", "--config", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "y"))
    assert missing.returncode == 2 and "cannot read parameter file" in missing.stderr
    # a detector or evaluator section may not ask for other float kernels than the learner's
    for section in ("dpa_evaluator", "dpa_detector"):
        other = tmp_path / f"{section}.yaml"
        other.write_text(
            f"dpa_learner:\n  ros__parameters:\n    task_source: detector\n"
            f"{section}:\n  ros__parameters:\n    float_kernels: portable\n"
        )
        refused = dpa("train", "--config", str(other), "--out", str(tmp_path / section))
        assert refused.returncode == 2 and "every node of a run runs the learner's" in refused.stderr
        assert not (tmp_path / section).exists()
