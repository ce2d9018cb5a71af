"""`dpa run`, the main job, as a user runs it: DPA through the nodes and plain PPO in-process
beside it, then the two side by side."""

import copy
import json

import pytest
import yaml
from test_up import TINY, dpa

from dpa_bringup.main_job import plain_ppo
from dpa_bringup.run_plan import plan_from_doc
from dpa_bringup.up import RunFolders
from dpa_msgs_py import contract
from dpa_msgs_py.record_log import read_evaluations

pytestmark = pytest.mark.nodes  # a `dpa up` and a `dpa train`

TASKS = ["vanilla", "backward"]


def test_plain_ppo_is_the_experiment_with_every_anchoring_method_off():
    learner = {"anchor": {"schedule": "kl_target", "kl_target": 0.2}, "ewc": {"enabled": True, "lam": 5.0}}
    doc = {contract.LEARNER_NODE.name: {"ros__parameters": learner}}
    plain = plan_from_doc(plain_ppo(doc)).learner  # a file the learner reads
    assert (plain.anchor.lam, plain.anchor.schedule) == (0.0, "constant")
    assert not (plain.ewc.enabled or plain.bc_replay.enabled or plain.consolidation.enabled)
    assert plain.ewc.lam == 5.0  # the rest of the file as it was
    assert learner["anchor"]["kl_target"] == 0.2 and learner["ewc"]["enabled"]  # a copy
    # an experiment that leaves the learner to its defaults
    assert plan_from_doc(plain_ppo({})).learner.anchor.lam == 0.0


def test_dpa_run_trains_dpa_and_plain_ppo_side_by_side_and_says_what_each_kept(tmp_path):
    """Both start from the same seed: their first block is the same run (in-process and through
    the nodes give the same numbers), and the anchor makes the second block's differ."""
    doc = copy.deepcopy(TINY)
    doc["dpa_up"]["ros__parameters"]["detector"] = False
    doc["dpa_sim"]["ros__parameters"]["tasks"] = TASKS
    learner = doc["dpa_learner"]["ros__parameters"]
    learner.update(task_input=True, eval_every=2048, total_env_steps=8192)
    learner["anchor"] = {"tau": [-1e9, -1e9], "tasks": TASKS, "lam": 1.0}
    doc["dpa_evaluator"] = {"ros__parameters": {"eval_episodes": 2, "max_episode_steps": 100}}
    config = tmp_path / "pair.yaml"
    config.write_text(yaml.safe_dump(doc))
    out = tmp_path / "run"
    result = dpa("run", "--config", str(config), "--out", str(out))
    assert result.returncode == 0, result.stdout + result.stderr
    for name in ("DPA", "plain PPO"):
        assert f"[dpa run] {name}: vanilla's evaluated return " in result.stdout
    assert f"[dpa run] side by side: {out / 'side_by_side.png'}" in result.stdout
    assert (out / "side_by_side.png").stat().st_size > 10_000
    assert (out / "dpa" / "bag").is_dir() and (out / "dpa" / "report" / "summary.md").exists()
    ppo_config = json.loads((out / "ppo" / contract.CONFIG_FILE).read_text())[contract.LEARNER_NODE.name]
    assert ppo_config["anchor.lam"] == 0.0 and ppo_config["anchor.schedule"] == "constant"
    evaluations = {
        "dpa": read_evaluations(RunFolders(out / "dpa").learner / contract.EVAL_FILE),
        "ppo": read_evaluations(out / "ppo" / contract.EVAL_FILE),
    }
    switch = doc["dpa_sim"]["ros__parameters"]["switch_every"]
    first, second = (
        {k: [e for e in v if keep(e.env_steps)] for k, v in evaluations.items()}
        for keep in (
            lambda t: t <= switch,
            lambda t: t > switch,
        )
    )
    assert first["dpa"] and first["dpa"] == first["ppo"]
    assert second["dpa"] and second["dpa"] != second["ppo"]
    # a second run into the same folder is refused before anything starts
    again = dpa("run", "--config", str(config), "--out", str(out))
    assert again.returncode == 2 and "is not empty" in again.stderr


def test_dpa_run_refuses_a_bad_experiment_file_before_starting_anything(tmp_path):
    config = tmp_path / "bad.yaml"
    config.write_text(yaml.safe_dump({"dpa_learner": {"ros__parameters": {"total_env_steps": "many"}}}))
    result = dpa("run", "--config", str(config), "--out", str(tmp_path / "run"))
    assert (
        result.returncode == 2
        and result.stderr.startswith("dpa run: ")
        and "total_env_steps" in result.stderr
    )
    assert not (tmp_path / "run").exists()
