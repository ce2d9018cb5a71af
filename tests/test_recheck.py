"""`dpa recheck` on a real archived cell: a short run, rerun from its trial file."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest
import yaml

from dpa_msgs_py import contract
from dpa_msgs_py.record_log import append_record, read_evaluations, read_rechecks
from dpa_msgs_py.records import Recheck

# 4 cheetahs, an update every 64 env-steps, both bodies evaluated every 256 env-steps; eager,
# as every archived cell ran.
TRIAL = {
    contract.SIM_NODE.name: {"ros__parameters": {"num_envs": 4, "max_episode_steps": 40, "seed": 5}},
    contract.LEARNER_NODE.name: {
        "ros__parameters": {
            "total_env_steps": 1024,
            "eval_every": 256,
            "ppo": {
                "num_steps": 16,
                "num_minibatches": 2,
                "update_epochs": 1,
                "seed": 5,
                "update_backend": "eager",
            },
        }
    },
    contract.EVALUATOR_NODE.name: {"ros__parameters": {"eval_episodes": 2}},
}
EARLIER_RECHECK = Recheck(steps=600, compared=4, first_difference="", machines=["a CPU"], commit="0000000")


def dpa(*args):
    return subprocess.run(["dpa", *args], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def archive(tmp_path_factory, slow):
    """ARCHIVE/lam-0/seed-5.yaml and the run it made, ARCHIVE/lam-0/seed-5/, as dpa archive lays them out.
    The tests recheck it in place (each reads its own recheck, the last one) or in a copy."""
    root = tmp_path_factory.mktemp("archive")
    trial = root / "lam-0" / "seed-5.yaml"
    trial.parent.mkdir()
    trial.write_text(yaml.safe_dump(TRIAL))
    done = dpa("train", "--config", str(trial), "--out", str(root / "lam-0" / "seed-5"), "--quiet")
    assert done.returncode == 0, done.stderr
    return root


@pytest.fixture
def copied(archive, tmp_path):
    """A copy of the archive to tamper with, and its cell, with one earlier recheck on record
    (in place of whatever the tests before left in the archive's)."""
    copy = tmp_path / "archive"
    shutil.copytree(archive, copy)
    cell = copy / "lam-0" / "seed-5"
    (cell / contract.RECHECKS_FILE).unlink(missing_ok=True)
    append_record(cell / contract.RECHECKS_FILE, EARLIER_RECHECK)
    return copy, cell


def test_a_cell_rerun_on_the_machine_that_ran_it_gives_its_evaluations(archive):
    done = dpa("recheck", str(archive), "--steps", "600")
    assert done.returncode == 0, done.stderr
    machine = json.loads((archive / "lam-0" / "seed-5" / contract.RUN_FILE).read_text())["machines"][0]
    assert (
        f"lam-0/seed-5: the same numbers (4 evaluations); archived from {machine}, rerun on {machine}"
        in done.stdout
    )
    assert "1 of 1 cells gave their archived numbers (their first 600 env-steps" in done.stdout
    check = read_rechecks(archive / "lam-0" / "seed-5" / contract.RECHECKS_FILE)[-1]  # the evidence, kept
    assert check.same and (check.steps, check.compared, check.machines) == (600, 4, [machine])


def test_more_steps_than_the_cell_ran_rerun_it_whole_and_compare_every_evaluation(archive):
    done = dpa("recheck", str(archive), "lam-0/seed-5", "--steps", "100000")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "lam-0/seed-5: the same numbers (8 evaluations)" in done.stdout  # its last one too
    assert read_rechecks(archive / "lam-0" / "seed-5" / contract.RECHECKS_FILE)[-1].steps == 1024


def test_an_archived_evaluation_that_differs_is_named(copied):
    tampered, cell = copied
    evaluations = cell / contract.EVAL_FILE
    rows = [json.loads(line) for line in evaluations.read_text().splitlines()]
    rows[3]["return_std"] += 1e-9  # the second evaluation's bigleg row, one field, in its last digits
    evaluations.write_text("".join(json.dumps(r) + "\n" for r in rows))
    done = dpa("recheck", str(tampered), "lam-0/seed-5", "--steps", "600")
    assert done.returncode == 1
    assert (
        f"DIFFERENT numbers: evaluation 1 of {rows[3]['task']} at {rows[3]['env_steps']} env-steps"
        in done.stdout
    )
    assert "(return_std)" in done.stdout
    check = read_rechecks(cell / contract.RECHECKS_FILE)[-1]
    assert not check.same and check.first_difference.startswith("evaluation 1 of")


def test_a_cell_reruns_with_its_archived_copy_of_the_morphology_file_its_run_read(copied, tmp_path):
    """The trial file names the morphology file where the machine that ran it had one: gone here.
    The rerun reads the cell's copy instead, and nothing else: a copy that makes bigleg another
    body changes bigleg's evaluations."""
    archive, cell = copied
    trial = archive / "lam-0" / "seed-5.yaml"
    doc = yaml.safe_load(trial.read_text())
    doc[contract.SIM_NODE.name]["ros__parameters"]["morphology_file"] = str(tmp_path / "gone.yaml")
    trial.write_text(yaml.safe_dump(doc))
    (cell / contract.MORPHOLOGY_COPY_FILE).write_text("bodies: {}\n")  # no more bodies than every install's
    done = dpa("recheck", str(archive), "lam-0/seed-5", "--steps", "600")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "lam-0/seed-5: the same numbers (4 evaluations)" in done.stdout
    other = "bodies: {halfcheetah: {bigleg: {geoms: {bshin: {length: 2.0}}}}}\n"
    (cell / contract.MORPHOLOGY_COPY_FILE).write_text(other)
    done = dpa("recheck", str(archive), "lam-0/seed-5", "--steps", "600")
    assert done.returncode == 1 and "DIFFERENT numbers: evaluation 0 of bigleg" in done.stdout, done.stdout


def test_a_stop_before_the_first_evaluation_compares_nothing_and_is_no_pass(archive):
    done = dpa("recheck", str(archive), "--steps", "100")
    assert done.returncode == 1 and "no evaluation before the stop to compare" in done.stdout


def test_a_corrupt_archived_evaluation_log_is_refused_by_name_and_nothing_is_recorded(copied):
    broken, cell = copied
    (cell / contract.EVAL_FILE).write_text((cell / contract.EVAL_FILE).read_text() + "not json\n")
    done = dpa("recheck", str(broken), "lam-0/seed-5", "--steps", "600")
    assert done.returncode == 2 and "eval.jsonl line 9 is not a record" in done.stderr
    assert read_rechecks(cell / contract.RECHECKS_FILE) == [EARLIER_RECHECK]


def test_an_unknown_cell_is_refused_and_nothing_runs(archive):
    done = dpa("recheck", str(archive), "lam-1/seed-5")
    assert done.returncode == 2 and "no cell lam-1/seed-5" in done.stderr


def test_a_cell_archived_before_the_update_backend_existed_reruns_eager(tmp_path, slow):
    """Its trial file and config.json say nothing of `ppo.update_backend`: it ran eager, and is
    rerun eager (the compiled update, checked here too, gives other numbers)."""
    cell = tmp_path / "archive" / "lam-0" / "seed-5"
    cell.parent.mkdir(parents=True)
    eager = yaml.safe_load(yaml.safe_dump(TRIAL))
    # as the old code ran
    eager[contract.LEARNER_NODE.name]["ros__parameters"]["ppo"]["update_backend"] = "eager"
    (tmp_path / "eager.yaml").write_text(yaml.safe_dump(eager))
    done = dpa("train", "--config", str(tmp_path / "eager.yaml"), "--out", str(cell), "--quiet")
    assert done.returncode == 0, done.stderr
    (cell.parent / "seed-5.yaml").write_text(yaml.safe_dump(TRIAL))  # as the old sweep wrote it
    config = json.loads((cell / contract.CONFIG_FILE).read_text())
    assert config[contract.LEARNER_NODE.name].pop("ppo.update_backend") == "eager"
    (cell / contract.CONFIG_FILE).write_text(json.dumps(config))  # as the old code wrote it

    done = dpa("recheck", str(tmp_path / "archive"), "--steps", "600")
    assert done.returncode == 0, done.stderr
    assert "lam-0/seed-5: the same numbers (4 evaluations)" in done.stdout
    compiled = yaml.safe_load(yaml.safe_dump(TRIAL))
    compiled[contract.LEARNER_NODE.name]["ros__parameters"]["ppo"]["update_backend"] = "compiled"
    (tmp_path / "compiled.yaml").write_text(yaml.safe_dump(compiled))
    other = dpa(
        "train",
        "--config",
        str(tmp_path / "compiled.yaml"),
        "--total-steps",
        "600",
        "--out",
        str(tmp_path / "compiled"),
        "--quiet",
    )
    assert other.returncode == 0, other.stderr
    returns = [
        [e.return_mean for e in read_evaluations(run / contract.EVAL_FILE)][:4]
        for run in (cell, tmp_path / "compiled")
    ]
    assert len(returns[0]) == 4 and returns[0] != returns[1]
