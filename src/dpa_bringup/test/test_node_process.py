import subprocess

import pytest

from dpa_bringup.cli import build_parser, main
from dpa_bringup.node_process import (
    DOMAIN_ID_RANGE,
    NodeProcess,
    isolated_env,
    pick_domain_id,
    ros_args,
    usable_domain_ids,
)
from dpa_msgs_py.records import PPOStats, UpdateStats


def test_ros_args_format_every_kind_of_value():
    args = ros_args({"n": 4, "hz": 2.5, "on": True, "tasks": ["a", "b"], "name": "x"}, params_file="p.yaml")
    assert args == [
        "--ros-args",
        "--params-file",
        "p.yaml",
        "-p",
        "n:=4",
        "-p",
        "hz:=2.5",
        "-p",
        "on:=true",
        "-p",
        "tasks:=['a','b']",
        "-p",
        "name:=x",
    ]


def test_domains_are_valid_and_isolated():
    assert all(pick_domain_id(salt) in DOMAIN_ID_RANGE for salt in range(300))
    env = isolated_env(17, base={"PATH": "/bin", "ROS_DOMAIN_ID": "0"})
    assert env["ROS_DOMAIN_ID"] == "17" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["PATH"] == "/bin"


def test_domains_can_be_kept_to_a_range_and_a_bad_range_is_refused(monkeypatch):
    monkeypatch.setenv("DPA_DOMAIN_IDS", "40-42")
    assert {pick_domain_id(salt) for salt in range(30)} == {40, 41, 42}
    assert usable_domain_ids({}) == DOMAIN_ID_RANGE
    for bad in ("40", "a-b", "0-10", "50-40", "90-102"):
        with pytest.raises(ValueError, match="DPA_DOMAIN_IDS"):
            usable_domain_ids({"DPA_DOMAIN_IDS": bad})


@pytest.mark.nodes
def test_node_process_logs_and_reports_its_exit(tmp_path):
    proc = NodeProcess("dpa_sim.sim_node", 33, ["--ros-args", "-p", "num_envs:=0"], tmp_path, "bad_sim")
    assert proc.proc.wait(60) == 1
    assert proc.stop() == 1
    assert "num_envs must be >= 1" in proc.log_tail()


def test_cli_parses_its_subcommands_and_passes_exit_codes_through(tmp_path, capsys):
    parser = build_parser()
    assert parser.parse_args(["task", "bigleg"]).name == "bigleg"
    args, extra = parser.parse_known_args(["sim", "--ros-args", "-p", "num_envs:=4"])
    assert args.takes_ros_args and extra == ["--ros-args", "-p", "num_envs:=4"]  # for the node, untouched
    with pytest.raises(SystemExit):
        parser.parse_args(["fly"])
    with pytest.raises(SystemExit):
        main(["task", "bigleg", "--ros-args"])  # only `sim` takes the node's arguments
    assert main(["bench", "nope"]) == 2
    assert main(["analyse", str(tmp_path)]) == 2  # not a bag: refused, nothing written
    assert "neither a rosbag2 bag" in capsys.readouterr().err and not (tmp_path / "analysis").exists()
    assert main(["detect-eval", "--methods", "psychic"]) == 2


def test_ros2_run_entry_point_of_dpa(repo_root):
    """`ros2 run dpa_bringup dpa` runs install/dpa_bringup/lib/dpa_bringup/dpa."""
    script = repo_root / "install" / "dpa_bringup" / "lib" / "dpa_bringup" / "dpa"
    assert script.exists(), "build the workspace first (make build)"
    out = subprocess.run([str(script), "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "task" in out.stdout


def test_quality_score_is_the_last_k_episode_mean(tmp_path):
    import json

    from dpa_bringup.bench.quality import summarise

    for seed, last in ((1, 1800.0), (2, 1600.0)):
        run = tmp_path / f"s{seed}"
        run.mkdir()
        rows = [
            UpdateStats(**vars(PPOStats.skipped()), update=k, good_return_mean=g)
            for k, g in enumerate((None, 900.0, last, None))
        ]
        (run / "metrics.jsonl").write_text("".join(json.dumps(r.as_row()) + "\n" for r in rows))
    result = summarise({1: tmp_path / "s1", 2: tmp_path / "s2"})
    assert result["per_seed"] == {1: 1800.0, 2: 1600.0} and result["mean"] == 1700.0
    assert abs(result["std"] - 141.42) < 0.01
