"""run_progress (`dpa progress`): each run's state from its files and its lock, its env-steps,
the rate of the attempt now running, and planned runs from the sweep's files."""

from __future__ import annotations

import yaml

from dpa_bringup.run_lock import RUN_LOCK_FILE, hold_run_folder
from dpa_bringup.run_progress import (
    FINISHED,
    INTERRUPTED,
    NEW,
    RUNNING,
    UNLOCKED,
    progress_table,
    sweep_progress,
)
from dpa_msgs_py import contract
from dpa_msgs_py.record_log import MetricsLog
from dpa_msgs_py.records import PPOStats, UpdateStats
from dpa_runtime.run_status import RunStatus, write_status


def logged(run_dir, *updates):
    """metrics.jsonl rows (env_steps, wall_s): wall_s starts again at each resume."""
    log = MetricsLog(run_dir / contract.METRICS_FILE)
    for steps, wall in updates:
        log.write(UpdateStats(**vars(PPOStats.skipped()), env_steps=steps, wall_s=wall, env_steps_per_s=1.0))
    log.close()


def test_each_run_of_a_sweep_folder_gets_its_state_steps_and_rate(tmp_path, hold_elsewhere):
    out = tmp_path / "sweep"
    done, cut, held, old = (out / "lam-0" / f"seed-{n}" for n in (1, 2, 3, 4))
    with hold_run_folder(done):
        logged(done, (500, 5.0), (1000, 10.0))
        write_status(done, RunStatus(FINISHED, "abc", env_steps=1000, total_env_steps=1000, resumes=2))
    with hold_run_folder(cut):  # killed in its second attempt: the lock is gone, run.json says running
        write_status(cut, RunStatus(contract.RUN_RUNNING, "abc", total_env_steps=1000, resumes=1))
        logged(cut, (100, 10.0), (200, 20.0), (300, 30.0), (400, 5.0), (600, 15.0))
    old.mkdir(parents=True)  # run by code without the lock: nothing tells whether it goes on
    write_status(old, RunStatus(contract.RUN_RUNNING, "old", total_env_steps=1000))
    (out / "lam-0" / "seed-5.yaml").write_text(  # planned by the sweep, not started
        yaml.safe_dump({"dpa_learner": {"ros__parameters": {"total_env_steps": 9000}}})
    )
    (out / "lam-0" / "seed-2.interrupted-20261217T120000").mkdir()  # set aside: not a run
    (out / "lam-0" / "report").mkdir()
    holder = hold_elsewhere(held)
    write_status(held, RunStatus(contract.RUN_RUNNING, "abc", total_env_steps=1000))
    logged(held, (100, 1.0), (300, 3.0))
    runs = {r.run: r for r in sweep_progress(out)}
    table = progress_table(list(runs.values()))
    assert list(runs) == [f"lam-0/seed-{n}" for n in (1, 2, 3, 4, 5)]
    assert [r.state for r in runs.values()] == [FINISHED, INTERRUPTED, RUNNING, UNLOCKED, NEW]
    assert (runs["lam-0/seed-1"].env_steps, runs["lam-0/seed-1"].resumes) == (1000, 2)
    cut_run = runs["lam-0/seed-2"]
    assert (cut_run.env_steps, cut_run.env_steps_per_s) == (600, 20.0)  # over the second attempt only
    assert cut_run.left_s is None  # nothing is running it
    running = runs["lam-0/seed-3"]
    assert (running.pid, running.env_steps_per_s, running.left_s) == (holder.pid, 100.0, 7.0)
    assert (runs["lam-0/seed-5"].env_steps, runs["lam-0/seed-5"].total_env_steps) == (0, 9000)
    assert f"| lam-0/seed-3 | running (pid {holder.pid}) | 300 / 1,000 | 30 % | 100 | 7 s |" in table
    assert "5 runs: 1 finished, 1 running, 1 interrupted, 1 running or interrupted, 1 new" in table
    # left: 400 (interrupted) + 700 (running) + 1,000 (unlocked) + 9,000 (new), at 100/s
    assert "11,100 env-steps to go, ~2 min at the running runs' 100/s" in table


def test_one_run_folder_is_its_own_progress_and_a_folder_without_runs_has_none(tmp_path):
    run = tmp_path / "run"
    with hold_run_folder(run):
        write_status(run, RunStatus(contract.RUN_RUNNING, "abc", total_env_steps=1000))
    assert [(r.run, r.state) for r in sweep_progress(run)] == [("run", INTERRUPTED)]
    assert (run / RUN_LOCK_FILE).exists()
    assert sweep_progress(tmp_path / "missing") == [] and sweep_progress(run / "empty") == []
