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

import copy
import json
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from dpa_bringup.run_lock import RunInUse, hold_run_folder
from dpa_bringup.run_status import FINISHED
from dpa_msgs_py import contract
from dpa_msgs_py.params import ConfigError, load_params, option, read_params_file
from dpa_msgs_py.run_status import read_status

TRIAL_LOG = "trial.log"  # a trial's own output, beside its run folder's files


@dataclass
class SweepConfig:
    seeds: list[int] = option([1, 2, 3], "a run per seed (the sim's and PPO's seed) and setting")
    lambdas: list[float] = option(
        [0.0, 0.1, 1.0, 10.0], "fixed anchor weights lambda0 to compare (0: plain PPO)"
    )
    kl_targets: list[float] = option(
        [], "KL budgets of adaptive-weight settings (anchor schedule kl_target, lambda from 0)"
    )
    variants: list[str] = option(
        [],
        "named settings that change any parameters, each one YAML mapping 'NAME: {node: {param: "
        "value}}' (nested as in an experiment file, without ros__parameters); 'none: {}' runs the "
        "file as it is",
    )
    references: list[str] = option(
        [],
        "tasks also trained alone, from scratch, for one block of switch_every env-steps (setting "
        "ref-<task>): the single-task reference runs that `dpa report` computes forward transfer "
        "against",
    )
    baseline: str = option(
        "lam-0",
        "the setting `dpa report` compares the others with: one of this sweep's, or "
        "EXPERIMENT/SETTING of another experiment in the same report",
    )
    choose: bool = option(
        True,
        "whether `dpa report` takes a setting by the rules of dpa_analysis.answers (false for a "
        "control experiment, whose question is the difference itself: every answer is shown)",
    )
    in_process: bool = option(
        False, "each trial one in-process `dpa train` (resumable) instead of a `dpa up`"
    )
    retries: int = option(2, "a failed trial is tried again this many times (in-process: resumed)")

    def validate(self) -> None:
        if not self.seeds or not (self.lambdas or self.kl_targets or self.variants or self.references):
            raise ValueError(
                "seeds must not be empty, nor all of lambdas, kl_targets, variants and references"
            )
        if any(lam < 0 for lam in self.lambdas):
            raise ValueError(f"lambdas must be >= 0, got {self.lambdas}")
        if any(kl <= 0 for kl in self.kl_targets):
            raise ValueError(f"kl_targets must be > 0, got {self.kl_targets}")
        if self.retries < 0:
            raise ValueError(f"retries must be >= 0, got {self.retries}")


@dataclass(frozen=True)
class Setting:
    name: str
    params: dict  # node name -> what it sets in that node's parameters (nested)


def settings_of(sweep: SweepConfig, block_steps: int) -> list[Setting]:
    """The sweep's settings in order: fixed weights, adaptive weights, variants, single-task
    references (one block of `block_steps` env-steps each). ValueError for a malformed
    variant, a name used twice, or references without blocks."""
    learner, sim = contract.LEARNER_NODE.name, contract.SIM_NODE.name
    if sweep.references and block_steps <= 0:
        raise ValueError("references need the experiment's switch_every: a reference run is one block")
    references = [
        Setting(
            f"ref-{task}",
            {sim: {"initial_task": task, "switch_every": 0}, learner: {"total_env_steps": block_steps}},
        )
        for task in sweep.references
    ]
    fixed = [Setting(setting_name(lam), {learner: {"anchor": {"lam": float(lam)}}}) for lam in sweep.lambdas]
    adaptive = [
        Setting(
            f"kl-{kl:g}",
            {learner: {"anchor": {"schedule": "kl_target", "kl_target": float(kl), "lam": 0.0}}},
        )
        for kl in sweep.kl_targets
    ]
    settings = fixed + adaptive + [parse_variant(text) for text in sweep.variants] + references
    names = [s.name for s in settings]
    if len(set(names)) != len(names):
        raise ValueError(f"a setting name is used twice: {names}")
    return settings


def planned_runs(config: str | Path) -> dict[str, list[int]]:
    """The grid a plain `dpa sweep --config FILE` runs: each setting's name and its seeds.
    ConfigError or ValueError for a file whose sweep section is malformed."""
    sweep = load_params(SweepConfig, config, contract.SWEEP_SECTION)
    sweep.validate()
    block_steps = int(read_params_file(config, contract.SIM_NODE.name).get("switch_every", 0))
    return {setting.name: list(sweep.seeds) for setting in settings_of(sweep, block_steps)}


def setting_name(lam: float) -> str:
    return f"lam-{lam:g}"


VARIANT_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")  # it names the setting's folder


def parse_variant(text: str) -> Setting:
    """'NAME: {node: {param: value}}' -> the Setting; ValueError saying what is wrong."""
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ValueError(f"variant {text!r} is not YAML: {err}") from None
    if not isinstance(doc, dict) or len(doc) != 1:
        raise ValueError(f"variant {text!r}: expected one 'NAME: {{node: {{param: value}}}}' mapping")
    ((name, params),) = doc.items()
    params = params or {}
    if not isinstance(name, str) or not VARIANT_NAME.fullmatch(name):
        raise ValueError(f"variant {text!r}: its name must be letters, digits, '.', '_' or '-'")
    if not isinstance(params, dict) or not all(isinstance(v, dict) for v in params.values()):
        raise ValueError(f"variant {name!r}: expected node names, each with a mapping of parameters")
    return Setting(name, params)


def chosen_variants(variants: list[str], names: list[str] | None) -> list[str]:
    """The variants (as the file gives them) named in `names`, in the file's order; all of
    them when `names` is None. ValueError for a name the file does not have."""
    if names is None:
        return variants
    by_name = {parse_variant(text).name: text for text in variants}
    unknown = [name for name in names if name not in by_name]
    if unknown:
        raise ValueError(
            f"unknown variant(s) {', '.join(unknown)}: the file has {', '.join(by_name) or 'none'}"
        )
    return [text for name, text in by_name.items() if name in names]


@dataclass
class RunOverrides:
    seed: int
    setting: dict  # Setting.params
    total_steps: int | None = None
    switch_every: int | None = None


def _params(doc: dict, node: str) -> dict:
    return doc.setdefault(node, {}).setdefault("ros__parameters", {})


def _merge(into: dict, changes: dict) -> None:
    """`changes` written into `into`, mapping by mapping (copied: a setting serves every seed)."""
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = copy.deepcopy(value)


def derive_experiment(doc: dict, o: RunOverrides) -> dict:
    """The experiment file of one run: the sweep's file with this run's setting and seed."""
    doc = yaml.safe_load(yaml.safe_dump(doc))  # a deep copy of plain data
    doc.pop(contract.SWEEP_SECTION, None)
    sim, learner = _params(doc, contract.SIM_NODE.name), _params(doc, contract.LEARNER_NODE.name)
    if o.total_steps is not None:
        learner["total_env_steps"] = o.total_steps
    if o.switch_every is not None:
        sim["switch_every"] = o.switch_every
    for node, params in o.setting.items():  # after the flags: a reference run is one block
        _merge(_params(doc, node), params)
    sim["seed"] = o.seed  # the sweep's seed, whatever a variant says
    learner.setdefault("ppo", {})["seed"] = o.seed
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
    """TRIAL_FINISHED, TRIAL_INTERRUPTED (a run folder that did not finish) or TRIAL_NEW."""
    status = read_status(run_dir)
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
        if resume and read_status(run_dir) is None:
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
            code = subprocess.run(trial.command(resume), stdout=log, stderr=subprocess.STDOUT).returncode
        if code == 0:
            continue  # it says finished in its run.json
        if code == 2 or attempts > trial.retries:  # 2: refused (bad input): trying again changes nothing
            return {
                "run": trial.run_dir,
                "state": f"failed ({code})",
                "attempts": attempts,
                "resumes": resumes,
            }


def _trial_log(run_dir: Path) -> Path:
    """Where a trial's attempts and their output go: beside its folder, which a rerun may set aside."""
    return run_dir.parent / f"{run_dir.name}.{TRIAL_LOG}"


def _say(text: str) -> None:
    print(f"[dpa sweep] {text}", flush=True)


def cores_per_trial(doc: dict, in_process: bool) -> int:
    """In-process: the sim's physics threads (the learner runs beside them); a `dpa up`
    keeps two cores busy (sim and learner processes)."""
    if not in_process:
        return 2
    return max(1, int(_params(doc, contract.SIM_NODE.name).get("physics_threads", 1)))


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

    ray.init(
        address=ray_address,
        num_cpus=None if ray_address else max_parallel * cpus,
        include_dashboard=False,
        log_to_driver=False,
        configure_logging=False,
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
    seeds: list[int] | None = None,
    lambdas: list[float] | None = None,
    total_steps: int | None = None,
    switch_every: int | None = None,
    kl_targets: list[float] | None = None,
    references: list[str] | None = None,
    variants: list[str] | None = None,
    in_process: bool | None = None,
    max_parallel: int | None = None,
    ray_address: str | None = None,
    serial: bool = False,
) -> int:
    config, out = Path(config), Path(out).resolve()  # absolute: Ray's workers run elsewhere
    try:
        sweep = load_params(SweepConfig, config, contract.SWEEP_SECTION)
        sweep.seeds = seeds or sweep.seeds
        sweep.lambdas = lambdas if lambdas is not None else sweep.lambdas
        sweep.kl_targets = kl_targets if kl_targets is not None else sweep.kl_targets
        sweep.references = references if references is not None else sweep.references
        sweep.variants = chosen_variants(sweep.variants, variants)
        sweep.in_process = sweep.in_process if in_process is None else in_process
        sweep.validate()
        if max_parallel is not None and max_parallel < 1:
            raise ValueError(f"--max-parallel must be >= 1, got {max_parallel}")
        doc = yaml.safe_load(config.read_text())
        read_params_file(config, contract.SIM_NODE.name)  # a broken file fails here, not in a trial
        if ray_address and not serial:
            check_reachable(ray_address)  # before anything is written
        trials = _write_trials(doc, sweep, out, total_steps, switch_every)
    except ConnectionError as err:
        print(f"dpa sweep: cannot reach the Ray cluster: {err}", file=sys.stderr)
        return 2
    except (ConfigError, ValueError, OSError, yaml.YAMLError) as err:
        print(f"dpa sweep: {err}", file=sys.stderr)
        return 2
    cpus = cores_per_trial(doc, sweep.in_process)
    parallel = max_parallel or max(1, (os.cpu_count() or 1) // cpus)
    states = [trial_state(Path(t.run_dir)) for t in trials]
    _say(
        f"{len(trials)} trials ({states.count(TRIAL_FINISHED)} finished, {states.count(TRIAL_INTERRUPTED)} "
        f"to resume, {states.count(TRIAL_NEW)} new), "
        + ("one after another" if serial else f"on Ray, {cpus} CPU(s) each, up to {parallel} at once")
    )
    if serial:
        results = []
        for n, trial in enumerate(trials, 1):
            _say(f"trial {n}/{len(trials)}: {trial.setting}, seed {trial.seed} -> {trial.run_dir}")
            results.append(run_trial(trial))
    else:
        try:
            results = execute(trials, parallel, cpus, ray_address)
        except ConnectionError as err:
            print(f"dpa sweep: cannot reach the Ray cluster at {ray_address}: {err}", file=sys.stderr)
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


# The sections a run's experiment file may have: the nodes', `dpa up`'s, and ROS's wildcard.
RUN_SECTIONS = {
    *(n.name for n in (contract.SIM_NODE, contract.LEARNER_NODE, contract.DETECTOR_NODE)),
    *(n.name for n in (contract.RECORDER_NODE, contract.EVALUATOR_NODE)),
    contract.UP_SECTION,
    "/**",
}


def check_run_file(doc: dict) -> None:
    """ConfigError when a run's experiment file names a section or a parameter that no node
    has, or a value a config refuses: before any trial is written or started."""
    from dpa_bringup.run_config import (
        TrainOverrides,
        load_evaluator_config,
        load_run_config,
        load_run_detector_config,
    )

    unknown = sorted(set(doc) - RUN_SECTIONS)
    if unknown:
        raise ConfigError(f"unknown sections {unknown}; known: {sorted(RUN_SECTIONS)}")
    with tempfile.NamedTemporaryFile("w", suffix=".yaml") as f:
        yaml.safe_dump(doc, f)
        f.flush()
        try:
            sim, learner = load_run_config(f.name, TrainOverrides())
            load_evaluator_config(f.name, sim, learner)
            load_run_detector_config(f.name, learner)
        except ValueError as err:  # ConfigError too; the temporary file's name says nothing
            raise ConfigError(str(err).replace(f"{f.name}: ", "")) from None


def _write_trials(
    doc: dict, sweep: SweepConfig, out: Path, total_steps: int | None, switch_every: int | None
) -> list[Trial]:
    """Each trial and its experiment file. ValueError (nothing written) when OUT holds another
    experiment's trial."""
    planned = []
    sim = doc.get(contract.SIM_NODE.name, {}).get("ros__parameters", {})
    settings = settings_of(
        sweep, int(switch_every if switch_every is not None else sim.get("switch_every", 0))
    )
    for seed in sweep.seeds:  # seed by seed: an interrupted sweep has every setting at a few seeds
        for setting in settings:
            run_dir = out / setting.name / f"seed-{seed}"
            experiment = run_dir.parent / f"seed-{seed}.yaml"
            derived = derive_experiment(doc, RunOverrides(seed, setting.params, total_steps, switch_every))
            if seed == sweep.seeds[0]:
                try:
                    check_run_file(derived)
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
