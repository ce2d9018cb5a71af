"""`dpa sweep`: one experiment over settings x seeds, as trials on Ray, then a summary.

    dpa sweep --config config/experiments/a_vanilla_bigleg.yaml --out /work/runs/A --in-process

The experiment file's `dpa_sweep` section names the seeds and the settings: fixed anchor
weights (`lambdas`, setting `lam-<lambda>`), adaptive ones (`kl_targets`, setting
`kl-<target>`: schedule kl_target from lambda 0) and `variants`, named settings that change
any parameters (`'terminate: {dpa_sim: {flip: {terminate_on_flip: true}}}'`), and
`references`, tasks trained alone for one block (setting `ref-<task>`: what `dpa report`
measures forward transfer against). Flags override the seeds, lambdas, KL targets and
references. A trial is one
(setting, seed): one `dpa up` (its own ROS domain, bag and report) or, with `in_process`, one
`dpa train` (one process, resumable), in OUT/<setting>/seed-<seed>/ with its experiment file
beside it.

The trials run as Ray tasks: on a Ray instance started for the sweep on this machine (at
most `--max-parallel` at once, default cores / cores per trial), or on an existing cluster
(`--ray-address`; OUT must then be a path every node sees). `--serial` runs them one after
another in this process instead, without Ray.

A sweep resumes: run again with the same OUT, it skips the finished trials and resumes the
interrupted ones (`dpa train --resume`: from the checkpoint, with the numbers the trial would
have had; `dpa up --resume`: each node from its checkpoint or progress file). A
trial that fails is tried again up to `retries` times the same way (our retries, not Ray's:
Ray would start it from zero). At the end the summary is written: per setting, the bags of
its `dpa up` runs analysed together (OUT/<setting>/report/), and OUT/sweep.md / sweep.json
side by side.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from dpa_bringup.node_process import DOMAIN_IDS_ENV
from dpa_bringup.run_lock import RunInUse, hold_run_folder
from dpa_bringup.run_overrides import RunOverrides
from dpa_bringup.run_plan import override, plan_from_doc, read_experiment
from dpa_bringup.sweep_config import Setting, SweepConfig, SweepRunner, load_sweep, settings_of
from dpa_learner.config import PPOConfig
from dpa_msgs_py import contract
from dpa_msgs_py.params import ConfigError
from dpa_runtime.run_status import FINISHED, read_status
from dpa_runtime.state_file import StateFileError
from dpa_sim.config import SimConfig

TRIAL_LOG = "trial.log"  # a trial's own output, beside its run folder's files
TRIAL_STOP_S = 60.0  # after a Ctrl-C, how long a trial may take to stop (a dpa up run stops five nodes)


def derive_experiment(
    doc: dict, setting: Setting, seed: int, total_steps: int | None = None, switch_every: int | None = None
) -> dict:
    """The experiment file of one trial: the sweep's file with this trial's setting and seed."""
    overrides = RunOverrides(seed, total_steps, switch_every, setting=setting.params)
    doc = override({k: v for k, v in doc.items() if k != contract.SWEEP_SECTION}, overrides)
    # A trial file names its update backend: what it runs must not change with the default.
    ppo = (
        doc.setdefault(contract.LEARNER_NODE.name, {}).setdefault("ros__parameters", {}).setdefault("ppo", {})
    )
    ppo.setdefault("update_backend", PPOConfig().update_backend)
    sim = doc[contract.SIM_NODE.name]["ros__parameters"]
    if sim.get("morphology_file"):  # trials run wherever Ray puts them: no path relative to here
        sim["morphology_file"] = str(Path(sim["morphology_file"]).resolve())
    return doc


@dataclass(frozen=True)
class Trial:
    setting: str
    seed: int
    run_dir: str
    experiment: str
    in_process: bool
    retries: int

    def command(self, resume: bool) -> list[str]:
        if self.in_process:
            resume_flag = ["--resume"] if resume else []
            return [
                "dpa",
                "train",
                "--config",
                self.experiment,
                "--out",
                self.run_dir,
                "--quiet",
                *resume_flag,
            ]
        if resume:
            return ["dpa", "up", "--resume", self.run_dir]
        return ["dpa", "up", "--config", self.experiment, "--out", self.run_dir]


# A trial's states, as trial_state gives them (`dpa progress` reads them too).
TRIAL_FINISHED, TRIAL_INTERRUPTED, TRIAL_NEW = "finished", "interrupted", "new"


def trial_state(run_dir: Path) -> str:
    """TRIAL_FINISHED, TRIAL_INTERRUPTED (a run folder that did not finish, or whose run.json
    cannot be read: its resume refuses it, saying why) or TRIAL_NEW."""
    try:
        status = read_status(run_dir)
    except StateFileError:
        return TRIAL_INTERRUPTED
    if status is not None:
        return TRIAL_FINISHED if status.state == FINISHED else TRIAL_INTERRUPTED
    return TRIAL_INTERRUPTED if run_dir.exists() and any(run_dir.iterdir()) else TRIAL_NEW


def run_trial(trial: Trial) -> dict:
    """One trial to its end: started or resumed, tried again on failure. Runs wherever Ray
    puts it (or here); everything it reads and writes is under the trial's folders."""
    run_dir = Path(trial.run_dir)
    attempts, resumes = 0, 0
    while True:
        state = trial_state(run_dir)
        if state == TRIAL_FINISHED:
            return {"run": trial.run_dir, "state": state, "attempts": attempts, "resumes": resumes}
        resume = state == TRIAL_INTERRUPTED
        if resume and not (run_dir / contract.RUN_FILE).exists():
            # Killed before it wrote its run.json: nothing to go on from; keep it aside, start again.
            # Under the folder's lock: a run that holds it (another sweep's trial, starting) stays.
            aside = run_dir.with_name(f"{run_dir.name}.interrupted-{time.strftime('%Y%m%dT%H%M%S')}")
            try:
                with hold_run_folder(run_dir):
                    run_dir.rename(aside)
            except RunInUse as err:
                with open(_trial_log(run_dir), "a") as log:
                    log.write(f"--- not started: {err}\n")
                return {"run": trial.run_dir, "state": "failed (2)", "attempts": attempts, "resumes": resumes}
            resume = False
        run_dir.mkdir(parents=True, exist_ok=True)
        attempts += 1
        resumes += resume
        with open(_trial_log(run_dir), "a") as log:
            log.write(f"--- attempt {attempts}: {' '.join(trial.command(resume))}\n")
            log.flush()
            code = _attempt(trial.command(resume), log)
        if code == 0:
            continue  # it says finished in its run.json
        if code == 2 or attempts > trial.retries:  # 2: refused (bad input): trying again changes nothing
            return {
                "run": trial.run_dir,
                "state": f"failed ({code})",
                "attempts": attempts,
                "resumes": resumes,
            }


def _attempt(command: list[str], log) -> int:
    """One attempt of a trial, its exit code. On Ctrl-C the trial stops by itself (its
    checkpoint written, its folder's lock released, its bag closed) before the sweep goes.
    A Ctrl-C at the terminal reaches both; a sweep signalled alone (`kill -INT`) passes it on."""
    proc = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        if not _in_terminal_foreground():
            proc.send_signal(signal.SIGINT)
        try:
            proc.wait(TRIAL_STOP_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        raise


def _in_terminal_foreground() -> bool:
    """Whether this process (and so its trial) is in its terminal's foreground process group,
    to which the terminal sends a Ctrl-C's SIGINT."""
    try:
        return os.tcgetpgrp(sys.stdin.fileno()) == os.getpgrp()
    except (OSError, ValueError):  # no terminal
        return False


def _trial_log(run_dir: Path) -> Path:
    """Where a trial's attempts and their output go: beside its folder, which a rerun may set aside."""
    return run_dir.parent / f"{run_dir.name}.{TRIAL_LOG}"


def _say(text: str) -> None:
    print(f"[dpa sweep] {text}", flush=True)


def cores_per_trial(sim: SimConfig, in_process: bool) -> int:
    """In-process: the sim's physics threads (the learner runs beside them); a `dpa up`
    keeps two cores busy (sim and learner processes)."""
    return max(1, sim.physics_threads) if in_process else 2


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """ConnectionError, with the reason, when a Ray address does not answer: at once, rather
    than after Ray's minutes of retries."""
    if address == "auto":
        return  # Ray looks for a cluster on this machine and says so itself
    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except (OSError, ValueError) as err:
        raise ConnectionError(f"{address} does not answer ({err})") from err


def execute(trials: list[Trial], max_parallel: int, cpus: int, ray_address: str | None) -> list[dict]:
    """The trials as Ray tasks of `cpus` CPUs each; the results in the trials' order."""
    import ray

    # The trials pick their ROS domains from the sweep's $DPA_DOMAIN_IDS, whatever environment
    # the Ray workers were started with (a cluster started elsewhere has its own).
    domains = os.environ.get(DOMAIN_IDS_ENV)
    ray.init(
        address=ray_address,
        num_cpus=None if ray_address else max_parallel * cpus,
        include_dashboard=False,
        log_to_driver=False,
        configure_logging=False,
        runtime_env={"env_vars": {DOMAIN_IDS_ENV: domains}} if domains else None,
    )
    try:
        task = ray.remote(num_cpus=cpus, max_retries=0)(run_trial)
        refs = {task.remote(t): t for t in trials}
        results: dict[str, dict] = {}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            result = ray.get(done[0])
            results[result["run"]] = result
            _say(f"{len(results)}/{len(trials)} done: {refs[done[0]].run_dir}: {result['state']}")
        return [results[t.run_dir] for t in trials]
    finally:
        ray.shutdown()


def run_sweep(
    config: str | Path,
    out: str | Path,
    changes: dict | None = None,
    run: RunOverrides | None = None,
    variants: list[str] | None = None,
    runner: SweepRunner | None = None,
) -> int:
    """The sweep of the experiment file `config` into `out`: its dpa_sweep section with
    `changes`, every trial's file with `run`'s total_steps and switch_every, only the
    `variants` named, run as `runner` says. 0 every trial finished, 1 some failed, 2 refused
    (nothing written)."""
    config, out = Path(config), Path(out).resolve()  # absolute: Ray's workers run elsewhere
    run, runner = run or RunOverrides(), runner or SweepRunner()
    try:
        sweep = load_sweep(config, changes or {}, variants)
        runner.validate()
        doc = read_experiment(config)
        plan = plan_from_doc(doc, str(config))  # a broken file fails here, not in a trial
        if runner.ray_address and not runner.serial:
            check_reachable(runner.ray_address)  # before anything is written
        trials = _write_trials(doc, sweep, out, run.total_steps, run.switch_every)
    except ConnectionError as err:
        print(f"dpa sweep: cannot reach the Ray cluster: {err}", file=sys.stderr)
        return 2
    except (ConfigError, ValueError, OSError) as err:
        print(f"dpa sweep: {err}", file=sys.stderr)
        return 2
    results = _run_trials(trials, cores_per_trial(plan.sim, sweep.in_process), runner)
    if results is None:
        return 2
    (out / "trials.json").write_text(json.dumps(results, indent=2) + "\n")
    summary = summarise_sweep(out, list(dict.fromkeys(t.setting for t in trials)))
    (out / "sweep.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "sweep.md").write_text(sweep_markdown(summary))
    _say(f"summary: {out / 'sweep.md'} (and sweep.json); per setting: {out}/<setting>/report/")
    failed = [r for r in results if r["state"] != "finished"]
    if failed:
        _say(f"{len(failed)} trial(s) failed: " + ", ".join(f"{r['run']} ({r['state']})" for r in failed))
    return 1 if failed else 0


def _run_trials(trials: list[Trial], cpus: int, runner: SweepRunner) -> list[dict] | None:
    """Every trial's result, one after another or on Ray; None when Ray cannot be reached."""
    parallel = runner.max_parallel or max(1, (os.cpu_count() or 1) // cpus)
    states = [trial_state(Path(t.run_dir)) for t in trials]
    _say(
        f"{len(trials)} trials ({states.count(TRIAL_FINISHED)} finished, {states.count(TRIAL_INTERRUPTED)} "
        f"to resume, {states.count(TRIAL_NEW)} new), "
        + ("one after another" if runner.serial else f"on Ray, {cpus} CPU(s) each, up to {parallel} at once")
    )
    if runner.serial:
        results = []
        for n, trial in enumerate(trials, 1):
            _say(f"trial {n}/{len(trials)}: {trial.setting}, seed {trial.seed} -> {trial.run_dir}")
            results.append(run_trial(trial))
        return results
    try:
        return execute(trials, parallel, cpus, runner.ray_address)
    except ConnectionError as err:
        print(f"dpa sweep: cannot reach the Ray cluster at {runner.ray_address}: {err}", file=sys.stderr)
        return None


def _write_trials(
    doc: dict, sweep: SweepConfig, out: Path, total_steps: int | None, switch_every: int | None
) -> list[Trial]:
    """Each trial and its experiment file. ValueError (nothing written) when OUT holds another
    experiment's trial."""
    planned = []
    # the schedule with the command line's --switch-every: the references' lengths come from it
    schedule = plan_from_doc(override(doc, RunOverrides(switch_every=switch_every))).sim.schedule()
    settings = settings_of(sweep, schedule)
    for seed in sweep.seeds:  # seed by seed: an interrupted sweep has every setting at a few seeds
        for setting in settings:
            run_dir = out / setting.name / f"seed-{seed}"
            experiment = run_dir.parent / f"seed-{seed}.yaml"
            derived = derive_experiment(doc, setting, seed, total_steps, switch_every)
            if seed == sweep.seeds[0]:  # refused before any trial is written or started
                try:
                    plan_from_doc(derived)
                except ValueError as err:  # ConfigError too
                    raise ValueError(f"setting {setting.name}: {err}") from None
            if experiment.exists() and yaml.safe_load(experiment.read_text()) != derived:
                raise ValueError(
                    f"{experiment} is another experiment's (it differs from this sweep's run); "
                    "choose another --out"
                )
            trial = Trial(setting.name, seed, str(run_dir), str(experiment), sweep.in_process, sweep.retries)
            planned.append((trial, derived))
    for trial, derived in planned:
        Path(trial.experiment).parent.mkdir(parents=True, exist_ok=True)
        Path(trial.experiment).write_text(yaml.safe_dump(derived, sort_keys=False))
    return [trial for trial, _ in planned]


def summarise_sweep(out: Path, settings: list[str]) -> dict:
    """Per setting: the across-seed analysis of its runs' bags (and its report folder)."""
    from dpa_analysis import analyse_bags, write_report
    from dpa_analysis.report import headline, to_json

    summary = {}
    for name in settings:
        bags = sorted((out / name).glob("seed-*/bag"), key=lambda b: int(b.parent.name.split("-")[1]))
        bags = [b for b in bags if trial_state(b.parent) == TRIAL_FINISHED]
        if not bags:
            continue
        report = out / name / "report"
        analysis = analyse_bags(bags, names=[b.parent.name for b in bags])  # each bag is read once
        write_report(analysis, report)
        result = to_json(analysis)
        summary[name] = {
            "runs": len(bags),
            "report": str(report),
            "across_runs": result.get("across_runs"),
            "runs_summary": [to_json(headline(r)) for r in analysis.runs],
        }
    return {"bench": "sweep", "settings": summary}


def sweep_markdown(summary: dict) -> str:
    """sweep.md: dpa_analysis's table of the settings, from sweep.json's run summaries."""
    from dpa_analysis.report import RunHeadline, sweep_table

    return sweep_table(
        {name: [RunHeadline(**h) for h in s["runs_summary"]] for name, s in summary["settings"].items()}
    )
