"""Where the runs of a sweep (or one run) stand: `dpa progress OUT`.

Reads what the runs write anyway, and touches nothing: run.json (finished or not), the last
rows of metrics.jsonl (env-steps, and the rate of the attempt now running), the kernel's
table of locks (is a process still on it?) and, for a trial the sweep has planned but not
started, the experiment file it wrote for it. A sweep's folder is OUT/<setting>/seed-<n>
with OUT/<setting>/seed-<n>.yaml beside it.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from pathlib import Path

from dpa_bringup.run_lock import RUN_LOCK_FILE, lock_holder
from dpa_bringup.sweep import TRIAL_FINISHED as FINISHED
from dpa_bringup.sweep import TRIAL_INTERRUPTED as INTERRUPTED
from dpa_bringup.sweep import TRIAL_NEW as NEW
from dpa_bringup.sweep import trial_state
from dpa_learner.config import LearnerConfig
from dpa_msgs_py import contract
from dpa_msgs_py.params import ConfigError, load_params
from dpa_msgs_py.record_log import last_rows
from dpa_runtime.run_status import read_status
from dpa_runtime.state_file import StateFileError

RUNNING = "running"  # beside the sweep's trial states: a process holds the folder's lock
UNLOCKED = "running or interrupted"  # run.json says running, and the code that ran it had no lock
MOVING = (RUNNING, UNLOCKED)  # states of a run that may be going on now
_SEED_DIR = re.compile(r"^seed-\d+$")
_RATE_ROWS = 50  # the rate is the mean over this many of the last updates


@dataclass
class RunProgress:
    run: str  # the folder, relative to the one asked about
    state: str  # one of FINISHED, RUNNING, INTERRUPTED, NEW, UNLOCKED
    pid: int | None  # the process holding the folder's lock
    env_steps: int
    total_env_steps: int | None  # None: a planned run whose file could not be read
    env_steps_per_s: float | None  # the attempt now running, over its last updates
    idle_s: float | None  # since metrics.jsonl was last written
    resumes: int

    @property
    def left_s(self) -> float | None:
        """Time to its end at its current rate (runs that may be running only)."""
        if self.state not in MOVING or not self.env_steps_per_s or self.total_env_steps is None:
            return None
        return max(self.total_env_steps - self.env_steps, 0) / self.env_steps_per_s


def run_progress(run_dir: Path, name: str) -> RunProgress:
    """One run folder's progress (the folder may not exist yet: then it is a planned run)."""
    try:
        status = read_status(run_dir)
    except StateFileError:  # a look must not fail: the run's resume says what is wrong
        status = None
    pid = lock_holder(run_dir)
    state = trial_state(run_dir)  # what the sweep makes of it: finished, interrupted or new
    if state != FINISHED and pid is not None:
        state = RUNNING
    elif state == INTERRUPTED and status is not None and not (run_dir / RUN_LOCK_FILE).exists():
        state = UNLOCKED
    metrics = run_dir / contract.METRICS_FILE
    if not metrics.exists():  # a `dpa up` run's learner writes into its own folder
        metrics = run_dir / contract.UP_LEARNER_DIR / contract.METRICS_FILE
    rows = last_rows(metrics)
    rate = None
    if rows:
        # rows of the attempt now running only: wall_s starts again at 0 when a run resumes
        attempt = [rows[-1]]
        for row in reversed(rows[:-1]):
            if row.wall_s >= attempt[-1].wall_s or len(attempt) > _RATE_ROWS:
                break
            attempt.append(row)
        first, last = attempt[-1], attempt[0]
        if last.wall_s > first.wall_s:
            rate = (last.env_steps - first.env_steps) / (last.wall_s - first.wall_s)
        elif last.wall_s > 0:
            rate = last.env_steps_per_s
    return RunProgress(
        run=name,
        state=state,
        pid=pid,
        env_steps=status.env_steps if state == FINISHED else (rows[-1].env_steps if rows else 0),
        total_env_steps=status.total_env_steps if status is not None else _planned_total(run_dir),
        env_steps_per_s=rate,
        idle_s=_age(metrics) if rows else None,
        resumes=status.resumes if status is not None else 0,
    )


def _age(path: Path) -> float | None:
    """Seconds since `path` was last written (None when it has gone meanwhile)."""
    try:
        return time.time() - path.stat().st_mtime
    except OSError:
        return None


def _planned_total(run_dir: Path) -> int | None:
    """The length the sweep's file for this run gives it (None without a readable one)."""
    try:
        return load_params(
            LearnerConfig, run_dir.with_name(f"{run_dir.name}.yaml"), contract.LEARNER_NODE.name
        ).total_env_steps
    except (ConfigError, OSError):
        return None


def sweep_progress(out: Path) -> list[RunProgress]:
    """Every run of a sweep's folder, planned ones included, by setting and seed; or the one
    run that `out` is. [] when there is none."""
    if any((out / name).exists() for name in (contract.RUN_FILE, RUN_LOCK_FILE, contract.METRICS_FILE)):
        return [run_progress(out, out.name)]
    runs = []
    for setting in sorted(p for p in out.iterdir() if p.is_dir()) if out.is_dir() else []:
        seeds = {p.name for p in setting.iterdir() if p.is_dir() and _SEED_DIR.match(p.name)}
        seeds |= {p.stem for p in setting.glob("seed-*.yaml") if _SEED_DIR.match(p.stem)}
        for seed in sorted(seeds, key=lambda s: int(s.split("-")[1])):
            runs.append(run_progress(setting / seed, f"{setting.name}/{seed}"))
    return runs


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def progress_table(runs: list[RunProgress]) -> str:
    """A Markdown table of the runs, and a line that adds them up."""
    lines = [
        "| run | state | env-steps | done | env-steps/s | left | last write | resumes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        state = f"{r.state} (pid {r.pid})" if r.pid is not None else r.state
        total = f"{r.total_env_steps:,}" if r.total_env_steps is not None else "?"
        done = f"{100 * r.env_steps / r.total_env_steps:.0f} %" if r.total_env_steps else "-"
        rate = f"{r.env_steps_per_s:,.0f}" if r.env_steps_per_s is not None else "-"
        idle = f"{_duration(r.idle_s)} ago" if r.idle_s is not None else "-"
        lines.append(
            f"| {r.run} | {state} | {r.env_steps:,} / {total} | {done} | {rate} | {_duration(r.left_s)} "
            f"| {idle} | {r.resumes} |"
        )
    counts = {s: sum(r.state == s for r in runs) for s in (FINISHED, RUNNING, INTERRUPTED, UNLOCKED, NEW)}
    summary = ", ".join(f"{n} {s}" for s, n in counts.items() if n)
    running = [r for r in runs if r.state in MOVING and r.env_steps_per_s]
    left = sum(max((r.total_env_steps or 0) - r.env_steps, 0) for r in runs if r.state != FINISHED)
    if running and left:
        # queued runs will get the cores the running ones free, so their summed rate is the pace
        pace = sum(r.env_steps_per_s for r in running)
        summary += f"; {left:,} env-steps to go, ~{_duration(left / pace)} at the running runs' {pace:,.0f}/s"
    runs_word = "run" if len(runs) == 1 else "runs"  # not answers.count: dpa_analysis takes 0.7 s to import
    return "\n".join(lines) + f"\n\n{len(runs)} {runs_word}: {summary or 'none'}\n"
