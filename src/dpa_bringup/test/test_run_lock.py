"""run_lock: one process a run folder, the lock gone with its holder however it ends."""

from __future__ import annotations

import os
import signal

import pytest

from dpa_bringup.run_lock import RUN_LOCK_FILE, RunInUse, hold_run_folder, lock_holder, run_holding


def test_a_folder_held_by_another_process_is_refused_until_that_process_is_killed(
    tmp_path, capsys, hold_elsewhere
):
    run = tmp_path / "run"
    holder = hold_elsewhere(run)
    assert lock_holder(run) == holder.pid  # from the kernel's lock table
    with pytest.raises(RunInUse, match=rf"{run} is in use by another run \(pid {holder.pid}\)"):
        with hold_run_folder(run):
            pass
    ran = []
    assert run_holding(run, "dpa train", lambda: ran.append(1) or 0) == 2 and not ran
    assert f"dpa train: {run} is in use by another run (pid {holder.pid})" in capsys.readouterr().err
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    # SIGKILL left no chance to clean up: the kernel dropped the lock
    assert lock_holder(run) is None and (run / RUN_LOCK_FILE).read_text() == f"{holder.pid}\n"
    assert run_holding(run, "dpa train", lambda: 7) == 7
    assert (run / RUN_LOCK_FILE).read_text() == f"{os.getpid()}\n"


def test_a_folder_the_run_created_and_left_empty_is_removed_and_one_with_files_kept(tmp_path):
    refused = tmp_path / "refused"
    assert run_holding(refused, "dpa up", lambda: 2) == 2
    assert not refused.exists()  # a refused run leaves no folder behind
    started = tmp_path / "started"
    assert run_holding(started, "dpa up", lambda: (started / "run.json").write_text("{}") and 0) == 0
    assert sorted(p.name for p in started.iterdir()) == [RUN_LOCK_FILE, "run.json"]
    existing = tmp_path / "existing"
    existing.mkdir()
    assert run_holding(existing, "dpa up", lambda: 0) == 0
    assert existing.exists()  # not the run's to remove


def test_a_sweep_leaves_a_trial_folder_another_run_holds_where_it_is(tmp_path, hold_elsewhere):
    """A folder without run.json is set aside by a sweep and started again, unless a run
    holds it (it may be one that has not written its run.json yet)."""
    from dpa_bringup.sweep import Trial, run_trial

    run = tmp_path / "lam-0" / "seed-1"
    run.mkdir(parents=True)
    (run / "config.json").write_text("{}")
    trial = Trial("lam-0", 1, str(run), str(tmp_path / "absent.yaml"), in_process=True, retries=0)
    holder = hold_elsewhere(run)
    result = run_trial(trial)
    assert (result["state"], result["attempts"]) == ("failed (2)", 0)
    assert sorted(p.name for p in run.iterdir()) == [RUN_LOCK_FILE, "config.json"]
    assert [p.name for p in run.parent.iterdir() if ".interrupted-" in p.name] == []
    assert f"in use by another run (pid {holder.pid})" in (run.parent / "seed-1.trial.log").read_text()
