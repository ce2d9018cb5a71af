"""`dpa sweep` on a local Ray instance: its trials give the numbers of one after another (and
`dpa archive` finds them equal), a rerun skips them, a sweep killed mid-trial resumes to the
numbers of an unbroken one, and an unreachable cluster is refused. A file of its own, so that
a test worker runs it beside test_sweep.py's other long tests (`conftest.LONG_FILES`)."""

import json
import os
import shutil
import signal
import subprocess
import time

import pytest
import yaml
from test_sweep import RUNS, TINY, rows, start_sweep, sweep, write

from dpa_msgs_py import contract

pytestmark = [pytest.mark.nodes, pytest.mark.slow]  # sweeps of trainings on Ray


@pytest.mark.timeout(900)  # four whole trainings, two reports: a limit against a hang (300 s was
# reached with two other trainings on the two cores)
def test_trials_on_local_ray_give_the_numbers_of_one_after_another_and_a_rerun_skips_them(tmp_path):
    config = write(tmp_path, TINY)
    on_ray = sweep(config, tmp_path / "ray", "--max-parallel", "2")
    assert on_ray.returncode == 0, on_ray.stdout + on_ray.stderr
    assert "on Ray, 1 CPU(s) each, up to 2 at once" in on_ray.stdout
    serial = sweep(config, tmp_path / "serial", "--serial")
    assert serial.returncode == 0, serial.stdout + serial.stderr
    for run in RUNS:
        ours, theirs = (
            rows(tmp_path / "ray" / run / contract.METRICS_FILE),
            rows(tmp_path / "serial" / run / contract.METRICS_FILE),
        )
        assert ours == theirs and len(ours) == 8, run
        assert rows(tmp_path / "ray" / run / contract.EVAL_FILE) == rows(
            tmp_path / "serial" / run / contract.EVAL_FILE
        )
    # the archive for the repo: the serial runs added, the same runs on Ray found to be equal
    archive = tmp_path / "archive"
    added = subprocess.run(
        ["dpa", "archive", str(tmp_path / "serial"), str(archive)], capture_output=True, text=True
    )
    assert added.returncode == 0 and "added: kl-0.0001/seed-2, lam-0/seed-2" in added.stdout, added.stderr
    same = subprocess.run(
        ["dpa", "archive", str(tmp_path / "ray"), str(archive)], capture_output=True, text=True
    )
    assert same.returncode == 0, same.stdout + same.stderr
    assert "already archived, the same numbers: kl-0.0001/seed-2, lam-0/seed-2" in same.stdout
    reported = {}  # the report from the archive is the report from the sweep's folder
    for name, folder in (("sweep", tmp_path / "serial"), ("archive", archive)):
        report = tmp_path / f"report-{name}"
        made = subprocess.run(
            ["dpa", "report", f"T={folder}", "--out", str(report)], capture_output=True, text=True
        )
        assert made.returncode == 0, made.stderr
        reported[name] = json.loads((report / "results.json").read_text())["experiments"]["T"]
        assert reported[name].pop("folder") == str(folder)
    assert reported["archive"] == reported["sweep"] and reported["sweep"]["settings"]["kl-0.0001"][
        "seeds"
    ] == [2]

    # a corrupt line in one run's log: archive and report name the file and line, lose nothing
    corrupt = tmp_path / "corrupt"
    shutil.copytree(tmp_path / "serial", corrupt)
    evals = corrupt / "lam-0" / "seed-2" / contract.EVAL_FILE
    lines = len(evals.read_text().splitlines())
    with open(evals, "a") as f:
        f.write('{"eval_index": 4, "env_steps"\n')
    told = subprocess.run(["dpa", "archive", str(corrupt), str(archive)], capture_output=True, text=True)
    assert told.returncode == 1, told.stdout + told.stderr
    assert "already archived, the same numbers: kl-0.0001/seed-2" in told.stdout
    assert f"cannot be read, left out: lam-0/seed-2 ({evals} line {lines + 1} is not a record" in told.stdout
    refused = subprocess.run(
        ["dpa", "report", f"T={corrupt}", "--out", str(tmp_path / "report-corrupt")],
        capture_output=True,
        text=True,
    )
    assert refused.returncode == 2 and f"{evals} line {lines + 1} is not a record" in refused.stderr
    assert not (tmp_path / "report-corrupt" / "README.md").exists()

    kl = rows(tmp_path / "serial" / "kl-0.0001" / "seed-2" / contract.METRICS_FILE)
    assert {r["anchor_lambda"] for r in kl[4:]} != {0.0}  # the adaptive weight moved

    again = sweep(config, tmp_path / "serial", "--serial")
    assert again.returncode == 0 and "(2 finished, 0 to resume, 0 new)" in again.stdout
    log = (tmp_path / "serial" / "lam-0" / "seed-2.trial.log").read_text()
    assert log.count("--- attempt") == 1  # nothing ran again

    other = write(tmp_path, {**TINY, "dpa_sim": {"ros__parameters": {"num_envs": 8}}})
    refused = sweep(other, tmp_path / "serial", "--serial")
    assert refused.returncode == 2 and "another experiment" in refused.stderr


def test_an_unreachable_ray_address_is_refused_at_once_and_nothing_is_written(tmp_path):
    started = time.monotonic()
    result = sweep(write(tmp_path, TINY), tmp_path / "out", "--ray-address", "127.0.0.1:1", timeout=120)
    assert result.returncode == 2 and "cannot reach the Ray cluster: 127.0.0.1:1" in result.stderr
    assert time.monotonic() - started < 60 and not (tmp_path / "out").exists()


@pytest.mark.timeout(900)
def test_a_ray_sweep_killed_mid_trial_resumes_to_the_numbers_of_an_unbroken_one(tmp_path):
    """SIGKILL of the whole sweep on Ray (its workers and trials too) once a trial has a
    checkpoint: the sweep run again resumes the cut trials, and every run's numbers are those
    of the same sweep run one trial after another without a break."""
    doc = yaml.safe_load(yaml.safe_dump(TINY))
    doc["dpa_learner"]["ros__parameters"].update(total_env_steps=4096, checkpoint_every_s=0.0)
    config = write(tmp_path, doc)
    out = tmp_path / "ray"
    # its own process group: the kill takes Ray's processes with it
    proc = start_sweep(config, out, "--max-parallel", "2", start_new_session=True)
    deadline = time.monotonic() + 300
    first = out / RUNS[0]
    while not (first / contract.RUN_CHECKPOINT_FILE).exists():
        assert time.monotonic() < deadline and proc.poll() is None, "no checkpoint came"
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    assert json.loads((first / contract.RUN_FILE).read_text())["state"] != "finished"
    again = sweep(config, out, "--max-parallel", "2")
    assert again.returncode == 0, again.stdout + again.stderr
    unbroken = sweep(config, tmp_path / "serial", "--serial")
    assert unbroken.returncode == 0, unbroken.stdout + unbroken.stderr
    for run in RUNS:
        for name in (contract.METRICS_FILE, contract.EVAL_FILE):
            assert rows(out / run / name) == rows(tmp_path / "serial" / run / name), (run, name)
