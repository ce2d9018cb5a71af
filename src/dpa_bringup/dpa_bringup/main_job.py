"""`dpa run` (`make run`), the main job: plain PPO and DPA side by side on a pair of tasks that
conflict, and what each did to the first task while it learned the second.

The default experiment (config/experiments/default.yaml) is DPA's run, through every node
(`dpa up`: the live line, the bag, the videos, its report) in OUT/dpa. Beside it, on the other
core, the same experiment with the anchor penalty off, plain PPO, trains in-process (`dpa
train`, in OUT/ppo): the learner and evaluator of the nodes in one process, which give the
numbers the nodes would for the same config and seed (test_learner_node). When both are done,
OUT/side_by_side.png shows each run's evaluated return on every task, and one line per run says
what the first task's return did while the next one trained.
"""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import yaml

from dpa_analysis.continual_metrics import RunEvaluation, evaluate_run
from dpa_analysis.plots import plot_runs
from dpa_bringup.run_plan import RunFolders, RunPlan, load_plan, read_experiment
from dpa_bringup.up import run_up
from dpa_learner.loss_terms import METHODS
from dpa_msgs_py import contract
from dpa_msgs_py.params import ConfigError
from dpa_msgs_py.record_log import read_evaluations

DPA, PPO = "DPA", "plain PPO"


def _say(text: str) -> None:
    print(f"[dpa run] {text}", flush=True)


def plain_ppo(doc: dict) -> dict:
    """The experiment `doc` as plain PPO: the anchor penalty off (a constant lambda of 0) and
    every other anchoring method too (Policy Consolidation, EWC, replay)."""
    doc = copy.deepcopy(doc)
    learner = doc.setdefault(contract.LEARNER_NODE.name, {}).setdefault("ros__parameters", {})
    anchor = learner.setdefault("anchor", {})
    anchor.pop("kl_target", None)
    anchor.update(lam=0.0, schedule="constant")
    for method in METHODS:
        learner.setdefault(method, {})["enabled"] = False
    return doc


def run_main_job(experiment: str | Path, out: str | Path) -> int:
    """DPA's run of `experiment` through the nodes, plain PPO's in-process beside it, then the
    two side by side; the first failure's exit code."""
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        return _refuse(f"{out} is not empty; choose another --out")
    try:
        plan = load_plan(experiment)  # a bad file is refused before anything starts
    except (ConfigError, ValueError) as err:
        return _refuse(err)
    out.mkdir(parents=True, exist_ok=True)
    ppo_file = out / "ppo.yaml"
    ppo_file.write_text(yaml.safe_dump(plain_ppo(read_experiment(experiment)), sort_keys=False))
    ppo_dir, ppo_log = out / "ppo", out / "ppo.log"  # side_by_side reads ppo_dir
    _say(f"{PPO} (the same experiment, lambda 0) trains in-process beside DPA: {ppo_dir}, log {ppo_log}")
    with ppo_log.open("w") as log:
        ppo = subprocess.Popen(
            ["dpa", "train", "--config", str(ppo_file), "--out", str(ppo_dir), "--quiet"],
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        try:
            code = run_up(experiment, out / "dpa")
            if ppo.poll() is None:
                _say(f"waiting for {PPO} to finish")
            ppo_code = ppo.wait()
        finally:
            if ppo.poll() is None:  # DPA's run stopped early (Ctrl-C): plain PPO's stops too
                ppo.terminate()
                ppo.wait()
    if ppo_code:
        _say(f"{PPO} failed (exit code {ppo_code}); its log: {ppo_log}")
    side_by_side(plan, out)
    return code or ppo_code


def _refuse(reason: object) -> int:
    print(f"dpa run: {reason}", file=sys.stderr)
    return 2


def side_by_side(plan: RunPlan, out: Path) -> None:
    """The two runs' evaluations in one figure, and a line each on what the first task kept
    (nothing where a run left no evaluation)."""
    evaluations = {
        DPA: RunFolders(out / "dpa").learner / contract.EVAL_FILE,
        PPO: out / "ppo" / contract.EVAL_FILE,
    }
    if not all(path.exists() for path in evaluations.values()):
        return
    total = plan.learner.total_env_steps
    blocks = plan.sim.schedule().blocks_until(total)
    runs = {name: evaluate_run(name, read_evaluations(path), blocks) for name, path in evaluations.items()}
    figure = plot_runs(runs, blocks, total, "plain PPO and DPA", out / "side_by_side.png")
    for name, run in runs.items():
        _say(first_task_line(name, run, blocks[0][0]))
    _say(f"side by side: {figure}")


def first_task_line(name: str, run: RunEvaluation, task: str) -> str:
    """What `task` (the first block's) kept: its evaluated return at the end of its first block
    and at the run's end."""
    learned = run.block_ends[0].returns.get(task) if run.block_ends else None
    final = run.final.get(task)
    if learned is None or final is None:
        return f"{name}: no evaluation of {task} at the end of its block and of the run"
    kept = f" ({final / learned:.0%} of it)" if learned > 0 else ""
    change = f"fell by {learned - final:.0f}" if final < learned else f"rose by {final - learned:.0f}"
    others = ", ".join(f"{t} {r:.0f}" for t, r in run.final.items() if t != task)
    return (
        f"{name}: {task}'s evaluated return {learned:.0f} at the end of its block, {final:.0f} at the "
        f"end of the run{kept}: {change}; the others at the end: {others}"
    )
