"""The `dpa` command: DPA-ROS for machines with or without the ros2 command-line tools.

    dpa run                  the main job: the default experiment (config/experiments/default.yaml)
    dpa up --config FILE     an experiment: every node as a process, a bag and a report at the end
    dpa demo                 the sim alone, free-running, with one task switch by service
    dpa sim [--ros-args ..]  sim_node (same as `ros2 run dpa_sim sim_node`)
    dpa task NAME            switch the sim's task (calls /dpa_sim/set_task/NAME)
    dpa events               print task-change and flip events as they come
    dpa train [flags]        a continual-learning run (in-process, or --ros through the nodes)
    dpa sweep --config FILE  an experiment over seeds x lambdas, with a summary across runs
    dpa progress OUT [..]    where a sweep's runs stand: env-steps, rate, time left, stale ones
    dpa analyse BAG [..]     plots and tables from recorded runs
    dpa archive SWEEP ARCHIVE a sweep's finished runs (kB each) into an archive for the repo
    dpa recheck ARCHIVE [..] rerun archived cells for their first env-steps: the same numbers?
    dpa report NAME=DIR[=CFG] the results report from sweep folders (docs/results)
    dpa detect-eval [flags]  the task-change and flip detectors' scoreboard
    dpa bench [NAME ...]     benchmarks; one JSON line each

One argparse parser with a sub-command each; each sub-command's function turns its flags into
the typed arguments of a library call and returns the exit code (0 done, 1 failed, 2 refused).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from dpa_bringup.shipped_config import DEFAULT_EXPERIMENT, PAPER_EXPERIMENT, QUALITY_CONFIG, shipped_config
from dpa_runtime.sigint import take_sigint

if TYPE_CHECKING:  # the commands import what they use when they run: `dpa --help` stays quick
    from dpa_learner.config import LearnerConfig
    from dpa_sim.config import SimConfig


def _default_out(prefix: str) -> str:
    return os.path.join("runs", time.strftime(f"{prefix}-%Y%m%d-%H%M%S"))


def _error(command: str, err: object, code: int = 2) -> int:
    print(f"dpa {command}: {err}", file=sys.stderr)
    return code


def _cmd_run(args: argparse.Namespace) -> int:
    from dpa_bringup.up import run_up

    return run_up(shipped_config(DEFAULT_EXPERIMENT), args.out or _default_out("default"))


def _cmd_up(args: argparse.Namespace) -> int:
    from dpa_bringup.up import run_up

    if args.resume:
        if args.config or args.out:
            return _error("up", "--resume OUT takes neither --config nor --out: the run's folder has both")
        return run_up(None, args.resume, resume=True)
    if not args.config:
        return _error("up", "--config is needed (or --resume OUT)")
    return run_up(args.config, args.out or _default_out("up"))


def _cmd_demo(args: argparse.Namespace) -> int:
    from dpa_bringup.demo import DemoConfig, run_demo

    return run_demo(DemoConfig(seed=args.seed))


def _cmd_sim(args: argparse.Namespace) -> int:
    from dpa_msgs_py.contract import SIM_NODE
    from dpa_sim.sim_node import main as sim_main

    return sim_main([SIM_NODE.executable, *args.ros_args])


def _domain_from_env() -> int | None:
    value = os.environ.get("ROS_DOMAIN_ID")
    return int(value) if value else None


def _cmd_task(args: argparse.Namespace) -> int:
    from dpa_bringup.graph_client import GraphClient
    from dpa_msgs_py.contract import set_task_service

    try:
        service = set_task_service(args.name)
    except ValueError as err:
        return _error("task", err)
    with GraphClient("dpa_task", domain_id=_domain_from_env()) as client:
        try:
            reply = client.call_trigger(service, timeout=args.timeout)
        except TimeoutError as err:
            return _error("task", err, 1)
    print(reply.message)
    return 0 if reply.success else 1


def _cmd_events(args: argparse.Namespace) -> int:
    from dpa_bringup.event_watch import watch_events

    try:
        watch_events(_domain_from_env(), count=args.count, timeout_s=args.timeout, as_json=args.json)
    except KeyboardInterrupt:
        pass
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from dpa_bringup.run_config import (
        TrainOverrides,
        load_evaluator_config,
        load_run_config,
        load_run_detector_config,
    )
    from dpa_bringup.run_lock import run_holding
    from dpa_msgs_py.params import ConfigError

    try:
        sim_cfg, learner_cfg = load_run_config(
            args.config,
            TrainOverrides(
                seed=args.seed,
                total_steps=args.total_steps,
                switch_every=args.switch_every,
                anchor_lambda=args.anchor_lambda,
                anchor_tau=args.anchor_tau,
                task=args.task,
            ),
        )
        # The file's dpa_detector section configures the detector an unsupervised run follows.
        detector_cfg = (
            load_run_detector_config(args.config, learner_cfg)
            if learner_cfg.task_source == "detector"
            else None
        )
        evaluator_cfg = load_evaluator_config(args.config, sim_cfg, learner_cfg)
    except (ConfigError, ValueError) as err:
        return _error("train", err)
    common = {"progress": not args.quiet, "detector_cfg": detector_cfg, "evaluator_cfg": evaluator_cfg}
    if args.ros and args.resume:
        return _error("train", "--resume goes on with in-process runs only (not --ros)")
    if args.record_stream and (args.ros or args.resume):
        return _error(
            "train", "--record-stream records an in-process run from its start (not --ros, --resume)"
        )
    # The folder's lock and checks before torch is imported: a refusal answers at once.
    return run_holding(Path(args.out), "dpa train", lambda: _train(args, sim_cfg, learner_cfg, common))


def _train(args: argparse.Namespace, sim_cfg: SimConfig, learner_cfg: LearnerConfig, common: dict) -> int:
    from dpa_bringup.run_folder import nothing_to_do

    if (
        not args.ros
        and (code := nothing_to_do(Path(args.out), sim_cfg, learner_cfg, args.resume)) is not None
    ):
        return code
    from dpa_bringup.train import train_in_process, train_with_ros

    if args.ros:
        return train_with_ros(sim_cfg, learner_cfg, Path(args.out), **common)
    try:
        stream = Path(args.record_stream) if args.record_stream else None
        return train_in_process(
            sim_cfg, learner_cfg, Path(args.out), resume=args.resume, record_stream=stream, **common
        )
    except KeyboardInterrupt:  # the run's checkpoint is whole (written atomically): say how to go on
        config = f"--config {args.config} " if args.config else ""
        print(
            f"\ndpa train: interrupted; go on with: dpa train {config}--out {args.out} --resume",
            file=sys.stderr,
        )
        return 130


def _cmd_sweep(args: argparse.Namespace) -> int:
    from dpa_bringup.sweep import run_sweep

    out = args.out or _default_out("sweep")
    try:
        return run_sweep(
            args.config,
            out,
            args.seeds,
            args.lambdas,
            args.total_steps,
            args.switch_every,
            kl_targets=args.kl_targets,
            references=args.references,
            variants=args.variants,
            in_process=True if args.in_process else None,
            max_parallel=args.max_parallel,
            ray_address=args.ray_address,
            serial=args.serial,
        )
    except KeyboardInterrupt as stop:  # finished trials are kept, cut ones resume from their checkpoints
        print(
            f"\ndpa sweep: interrupted ({stop}); go on with the same command and --out {out}",
            file=sys.stderr,
        )
        return 130


def _cmd_progress(args: argparse.Namespace) -> int:
    """0: shown; 2: an OUT is neither a sweep's folder nor a run's (nothing in it to show)."""
    from dpa_bringup.run_progress import progress_table, sweep_progress

    for out in args.out:
        runs = sweep_progress(Path(out))
        if not runs:
            return _error("progress", f"{out}: no run here (expected a dpa sweep's --out or a run's folder)")
        print(f"## {out}\n\n{progress_table(runs)}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    """0: written; 2: an EXPERIMENT is malformed, holds no finished run or a run whose files
    cannot be read (nothing written)."""
    from dpa_analysis.results import ExperimentSpec, NotAnExperiment, write_results
    from dpa_analysis.run_archive import ArchiveError
    from dpa_bringup.sweep import SweepConfig, planned_runs
    from dpa_msgs_py.contract import SWEEP_SECTION
    from dpa_msgs_py.params import ConfigError, load_params
    from dpa_msgs_py.record_log import RecordLogError

    specs = []
    for item in args.experiments:
        name, sep, rest = item.partition("=")
        folder, _, config = rest.partition("=")
        if not sep or not name or not Path(folder).is_dir():
            return _error("report", f"{item!r}: expected NAME=FOLDER[=CONFIG] with FOLDER a sweep's --out")
        try:  # the experiment file names the setting the others are compared with, and its grid
            sweep = load_params(SweepConfig, config or None, SWEEP_SECTION)
            planned = planned_runs(config) if config else None
        except ConfigError as err:  # it names the file
            return _error("report", err)
        except ValueError as err:  # a sweep section that `dpa sweep` would refuse
            return _error("report", f"{config}: {err}")
        specs.append(ExperimentSpec(name, Path(folder), config, sweep.baseline, planned, sweep.choose))
    notes = ""
    if args.notes:
        try:
            notes = Path(args.notes).read_text()
        except OSError as err:
            return _error("report", err)
    command = "dpa report " + " ".join(args.experiments) + f" --out {args.out}"
    command += f" --notes {args.notes}" if args.notes else ""
    try:
        readme = write_results(specs, Path(args.out), command, notes)
    except (NotAnExperiment, ArchiveError, RecordLogError) as err:  # each names the file
        return _error("report", err)
    print(f"dpa report: {readme} (and results.json, the figures)")
    return 0


def _cmd_archive(args: argparse.Namespace) -> int:
    """0: every finished run archived or already there with the same numbers; 1: some run
    differs from its archived copy, or has a file that cannot be read (left out, the others
    archived); 2: SWEEP is not a sweep's folder or ARCHIVE cannot be written."""
    from dpa_analysis.run_archive import ArchiveError, archive_sweep

    try:
        outcome = archive_sweep(Path(args.sweep), Path(args.archive))
    except ArchiveError as err:
        return _error("archive", err)
    for label, names in (
        ("added", outcome.added),
        ("already archived, the same numbers", outcome.same),
        ("not finished, left out", outcome.unfinished),
        ("DIFFERENT numbers from the archived run, left out", outcome.differ),
        ("cannot be read, left out", outcome.unreadable),
    ):
        if names:
            print(f"dpa archive: {label}: {', '.join(names)}")
    return 1 if outcome.differ or outcome.unreadable else 0


def _cmd_recheck(args: argparse.Namespace) -> int:
    """0: every cell checked gave its archived evaluations; 1: some did not (or made none to
    compare); 2: no such archive or cell, or a rerun failed."""
    from dpa_bringup.recheck import RecheckError, recheck

    if args.steps < 1:
        return _error("recheck", "--steps must be >= 1")
    try:
        checks = recheck(
            Path(args.archive), args.cells, args.steps, lambda c: print(f"dpa recheck: {c.line()}")
        )
    except RecheckError as err:
        return _error("recheck", err)
    same = sum(c.same for c in checks)
    print(
        f"dpa recheck: {same} of {len(checks)} cells gave their archived numbers "
        f"(their first {args.steps} env-steps, or all of a shorter run)"
    )
    return 0 if same == len(checks) else 1


def _cmd_analyse(args: argparse.Namespace) -> int:
    """0: written; 1: written, but no run had an episode; 2: a BAG could not be opened (nothing written)."""
    from dpa_analysis import NotABag, analyse_bags, write_report
    from dpa_analysis.report import read_line

    if args.rolling < 1:
        return _error("analyse", "--rolling must be >= 1")
    paths = [Path(b) for b in args.bags]
    out = Path(args.out) if args.out else (paths[0] / "analysis" if len(paths) == 1 else Path("analysis"))
    try:
        analysis = analyse_bags(paths, window=args.window, references=args.reference)
    except (NotABag, ValueError) as err:
        return _error("analyse", err)
    for run in analysis.data:
        for warning in run.warnings:
            print(f"dpa analyse: warning: {warning}", file=sys.stderr)
        print(read_line(run))
    files = write_report(analysis, out, rolling=args.rolling)
    print(f"returns plot: {files.returns_plot}\nflips plot: {files.flips_plot}\nsummary: {files.summary_md}")
    if files.eval_plot is not None:
        print(f"evaluation plot: {files.eval_plot}")
    print(files.summary_json)  # the last line: where the machine-readable summary is
    return 0 if any(r.episodes for r in analysis.data) else 1


def _scoreboard_config(args: argparse.Namespace):
    from dpa_bringup.scoreboard.evaluate import ScoreboardConfig
    from dpa_detector.config import load_detector_config

    config = ScoreboardConfig(
        seed=args.seed,
        switch_every=args.switch_every,
        switches=args.switches,
        num_envs=args.num_envs,
        max_delay=args.max_delay,
        learning=args.learning,
        flip_steps=args.flip_steps,
        torch_threads=args.torch_threads,
        methods=[m.strip() for m in args.methods.split(",") if m.strip()],
        detector=load_detector_config(args.config),
    )
    config.validate()
    return config


def _cmd_detect_eval(args: argparse.Namespace) -> int:
    from dpa_bringup.scoreboard.evaluate import evaluate, print_table
    from dpa_bringup.scoreboard.streams import policy_actor
    from dpa_learner.anchor_store import AnchorStoreError
    from dpa_msgs_py.params import ConfigError

    try:
        config = _scoreboard_config(args)
        if args.anchors is not None and not (Path(args.anchors) / "index.json").is_file():
            raise ValueError(f"--anchors {args.anchors}: not an anchor store (no index.json)")
        policy = policy_actor(Path(args.anchors), args.seed) if args.anchors is not None else None
    except (ConfigError, ValueError, AnchorStoreError) as err:  # e.g. no anchors, or an unusable weight file
        return _error("detect-eval", err)

    def note(text: str) -> None:  # progress, on stderr: stdout keeps the table and the JSON line
        if not args.quiet:
            print(text, file=sys.stderr, flush=True)

    result = evaluate(config, policy, note)
    if not args.quiet:
        print_table(result)
    print(json.dumps(result), flush=True)
    return 0


BENCHES = ("sim", "train", "update", "kernels", "detect")  # `make bench`; `quality` (~30 min) only when named


def _cmd_bench(args: argparse.Namespace) -> int:
    unknown = [n for n in args.names if n not in (*BENCHES, "quality")]
    if unknown:
        return _error("bench", f"unknown benchmark {unknown}; known: {[*BENCHES, 'quality']}")
    for name in args.names or BENCHES:
        if name == "sim":
            from dpa_bringup.bench.sim import run as run_sim

            result = run_sim(seconds=args.seconds)
        elif name == "train":
            from dpa_bringup.bench.train import run as run_train

            result = run_train(args.config or shipped_config(PAPER_EXPERIMENT), args.train_steps)
        elif name == "update":
            from dpa_bringup.bench.update import run as run_update

            result = run_update(args.config or shipped_config(PAPER_EXPERIMENT))
        elif name == "kernels":
            from dpa_bringup.bench.kernels import run as run_kernels

            result = run_kernels(args.config or shipped_config(PAPER_EXPERIMENT), args.train_steps)
        elif name == "detect":
            from dpa_bringup.scoreboard.evaluate import ScoreboardConfig, evaluate

            result = evaluate(ScoreboardConfig())
        else:
            from dpa_bringup.bench.quality import run as run_quality

            result = run_quality(args.config or shipped_config(QUALITY_CONFIG), args.seeds)
        print(json.dumps(result), flush=True)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from dpa_detector.config import METHODS
    from dpa_msgs_py.contract import RECHECK_STEPS

    parser = argparse.ArgumentParser(
        prog="dpa", description="DPA-ROS: continual RL with Dynamic Policy Anchoring on ROS 2."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="the main job: the default experiment, then its bag, plots and table")
    p.add_argument("--out", default=None, help="output folder (default runs/default-<date>-<time>)")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("up", help="run an experiment file: sim, learner, detector, recorder as processes")
    p.add_argument(
        "--config", default=None, help="experiment file (sections dpa_up, dpa_sim, dpa_learner, ...)"
    )
    p.add_argument("--out", default=None, help="output folder (default runs/up-<date>-<time>)")
    p.add_argument(
        "--resume",
        default=None,
        metavar="OUT",
        help="go on with the stopped or crashed run in OUT to its end",
    )
    p.set_defaults(func=_cmd_up)

    p = sub.add_parser(
        "demo", help="the sim alone, free-running with random actions, one task switch by service"
    )
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_demo)

    # The node's own arguments (--ros-args -p num_envs:=4 ...) are not the parser's: main() hands
    # them over untouched.
    p = sub.add_parser(
        "sim", help="run sim_node (arguments after it go to ROS, e.g. --ros-args -p num_envs:=4)"
    )
    p.set_defaults(func=_cmd_sim, takes_ros_args=True)

    p = sub.add_parser("task", help="switch the sim's task via /dpa_sim/set_task/NAME (uses ROS_DOMAIN_ID)")
    p.add_argument("name")
    p.add_argument("--timeout", type=float, default=10.0)
    p.set_defaults(func=_cmd_task)

    p = sub.add_parser(
        "events", help="print /dpa/task_change and /dpa/flip events as they come (uses ROS_DOMAIN_ID)"
    )
    p.add_argument("--count", type=int, default=0, help="stop after this many events (0: run until Ctrl-C)")
    p.add_argument("--timeout", type=float, default=0.0, help="stop after this many seconds (0: no limit)")
    p.add_argument("--json", action="store_true", help="one JSON object per event")
    p.set_defaults(func=_cmd_events)

    p = sub.add_parser("train", help="a continual-learning run from a config; writes DIR/metrics.jsonl")
    p.add_argument(
        "--config", default=None, help="ROS parameter file with dpa_learner (and dpa_sim) sections"
    )
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--total-steps", type=int, default=None)
    p.add_argument(
        "--switch-every", type=int, default=None, help="env-steps between task switches (0: never)"
    )
    p.add_argument(
        "--task",
        default=None,
        help="the task to start on (with --switch-every 0: a single-task "
        "reference run for `dpa analyse --reference`)",
    )
    p.add_argument("--anchor-lambda", type=float, default=None)
    p.add_argument("--anchor-tau", type=float, default=None, help="good-policy threshold for every task")
    p.add_argument("--out", default="runs/train", help="output folder")
    p.add_argument(
        "--ros", action="store_true", help="through sim_node + learner_node processes on their own domain"
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="go on with the interrupted run in --out from its last checkpoint (same numbers as unbroken)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument(
        "--record-stream",
        default=None,
        metavar="DIR",
        help="also save every step batch to DIR (a new folder) for replaying detectors over "
        "(scripts/detector_probe.py replay DIR); the numbers are those of the run without it",
    )
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser(
        "sweep",
        help="an experiment file over settings x seeds (its dpa_sweep section) as Ray trials; resumes",
    )
    p.add_argument("--config", required=True)
    p.add_argument(
        "--out",
        default=None,
        help="output folder (default runs/sweep-<date>-<time>); an earlier sweep's: finished trials "
        "are skipped, interrupted ones resumed",
    )
    p.add_argument("--seeds", type=int, nargs="+", default=None)
    p.add_argument(
        "--lambdas", type=float, nargs="*", default=None, help="fixed-lambda settings (none: no such setting)"
    )
    p.add_argument(
        "--kl-targets", type=float, nargs="*", default=None, help="adaptive-lambda settings' KL budgets"
    )
    p.add_argument(
        "--references",
        nargs="*",
        default=None,
        metavar="TASK",
        help="tasks also trained alone for one block (setting ref-<task>: forward transfer's reference)",
    )
    p.add_argument(
        "--variants",
        nargs="*",
        default=None,
        metavar="NAME",
        help="only these of the file's variants (by name; none: no variant)",
    )
    p.add_argument(
        "--in-process",
        action="store_true",
        help="each trial one in-process dpa train (resumable) instead of dpa up",
    )
    p.add_argument(
        "--max-parallel",
        type=int,
        default=None,
        help="trials at once on the local Ray (default: cores / cores per trial)",
    )
    p.add_argument("--ray-address", default=None, help="an existing Ray cluster (OUT must be shared storage)")
    p.add_argument(
        "--serial", action="store_true", help="one trial after another in this process, without Ray"
    )
    p.add_argument("--total-steps", type=int, default=None, help="override every run's length")
    p.add_argument("--switch-every", type=int, default=None)
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser(
        "progress",
        help="where a sweep's runs stand: env-steps, rate, time left, interrupted ones",
        description="Per run of OUT (a dpa sweep's --out, or one run's folder): finished, running "
        "(the pid holding its folder), interrupted (rerun the sweep to resume it) or new (planned, "
        "not started); its env-steps, the rate of the attempt now running, the time it has left at "
        "that rate and how long ago it last wrote. Reads the folders, changes nothing.",
    )
    p.add_argument("out", nargs="+", metavar="OUT", help="a sweep's --out or a run's folder")
    p.set_defaults(func=_cmd_progress)

    p = sub.add_parser(
        "archive",
        help="copy a sweep's finished runs (their evaluations and summaries) into an archive for the repo",
        description="Copies what dpa report reads of every finished run of SWEEP (config.json, run.json, "
        "eval.jsonl, task_changes.jsonl, a summary of metrics.jsonl: kilobytes, no checkpoints) into "
        "ARCHIVE/<setting>/seed-<n>/, which dpa report reads as it reads a sweep folder. A run already "
        "archived is compared, not overwritten: a rerun of the same (setting, seed) must give the same "
        "numbers.",
    )
    p.add_argument("sweep", metavar="SWEEP", help="a dpa sweep's --out")
    p.add_argument("archive", metavar="ARCHIVE", help="the archive's folder (made if missing)")
    p.set_defaults(func=_cmd_archive)

    p = sub.add_parser(
        "recheck",
        help="rerun archived cells for their first env-steps and compare their evaluations",
        description="Each CELL (<setting>/seed-<n>; default: every cell of ARCHIVE) runs its trial file "
        "(ARCHIVE/<setting>/seed-<n>.yaml) as a dpa train stopped after --steps env-steps; every "
        "evaluation it made before then must equal the archived one in every field. Each line names "
        "the machines of both runs: with native float kernels a seed repeats its numbers only on the "
        "kind of CPU that ran it (dpa_runtime.float_kernels).",
    )
    p.add_argument("archive", metavar="ARCHIVE", help="an archive (dpa archive's) or a sweep's --out")
    p.add_argument("cells", nargs="*", metavar="CELL", help="<setting>/seed-<n> (default: all)")
    p.add_argument(
        "--steps", type=int, default=RECHECK_STEPS, help=f"env-steps of each rerun ({RECHECK_STEPS})"
    )
    p.set_defaults(func=_cmd_recheck)

    p = sub.add_parser(
        "report",
        help="the results report (README.md, results.json, PNGs) from sweep folders",
        description="Per experiment (a dpa sweep's --out): the evaluated curves of every task per "
        "setting with 95 %% CI bands, forgetting, retention, final return and average performance "
        "with bootstrap CIs over seeds, and each setting against its baseline (the experiment file's "
        "dpa_sweep.baseline: plain PPO, lam-0, unless it names another, or EXPERIMENT/SETTING).",
    )
    p.add_argument(
        "experiments",
        nargs="+",
        metavar="NAME=FOLDER[=CONFIG]",
        help="a sweep's --out (and its experiment file)",
    )
    p.add_argument("--out", default="docs/results", help="the report's folder")
    p.add_argument("--notes", default=None, help="a Markdown file appended as is (what was not run, and why)")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser(
        "analyse",
        help="plots and tables (PNG, Markdown, JSON) from recorded bags",
        description="Plots and tables from recorded DPA runs: returns.png, flips.png, summary.md, "
        "summary.json. Each BAG is one run: a recording folder of splits, a rosbag2 bag folder "
        "or a bag file.",
    )
    p.add_argument("bags", nargs="+", metavar="BAG")
    p.add_argument(
        "--out", default=None, help="output folder (default: BAG/analysis, or ./analysis for several BAGs)"
    )
    p.add_argument(
        "--window",
        type=int,
        default=10,
        help="episodes at the start / end of a block that give its return after / before a switch",
    )
    p.add_argument("--rolling", type=int, default=20, help="episodes in the plotted rolling mean")
    p.add_argument(
        "--reference",
        nargs="+",
        default=[],
        metavar="RUN",
        help="single-task reference runs for the forward transfer (`dpa train --switch-every 0` "
        "folders with eval.jsonl, or bags), one or more per task",
    )
    p.set_defaults(func=_cmd_analyse)

    p = sub.add_parser(
        "detect-eval",
        help="score the detectors on streams with known switches",
        description="The task-change and flip detectors scored on streams with known switches "
        "(see dpa_bringup.scoreboard).",
    )
    p.add_argument("--seed", type=int, default=0, help="seeds the sims, the actions and the scripted flips")
    p.add_argument("--switch-every", type=int, default=100_000, help="env-steps between task switches")
    p.add_argument("--switches", type=int, default=5, help="task switches per stream (vanilla <-> bigleg)")
    p.add_argument("--num-envs", type=int, default=16, help="cheetahs stepped together")
    p.add_argument(
        "--max-delay",
        type=int,
        default=50_000,
        help="env-steps after a switch within which an event detects it (and before the next switch)",
    )
    p.add_argument(
        "--anchors", default=None, help="anchor store folder: adds a stream acted by its best anchor"
    )
    p.add_argument(
        "--learning",
        action="store_true",
        help="adds a stream acted by a PPO learner training from scratch on it (slow: ~10 min at the "
        "defaults)",
    )
    p.add_argument(
        "--methods", default=",".join(METHODS), help=f"comma-separated, any of {','.join(METHODS)}"
    )
    p.add_argument(
        "--config",
        default=None,
        help="detector parameters: the dpa_detector section of this file "
        "(e.g. config/detector.yaml; default: the built-in defaults)",
    )
    p.add_argument("--flip-steps", type=int, default=2000, help="batches of the flip stream (0: none)")
    p.add_argument("--torch-threads", type=int, default=1, help="torch threads (policy, dynamics detector)")
    p.add_argument("--quiet", action="store_true", help="print only the JSON line")
    p.set_defaults(func=_cmd_detect_eval)

    p = sub.add_parser(
        "bench", help=f"run benchmarks ({', '.join(BENCHES)}; quality when named); one JSON line each"
    )
    p.add_argument("names", nargs="*", metavar="NAME")
    p.add_argument("--seconds", type=float, default=2.0, help="length of each timed measurement (sim)")
    p.add_argument(
        "--config",
        default=None,
        help="run config of the train, update, kernels and quality benchmarks (default: "
        f"the shipped {PAPER_EXPERIMENT} for train, update and kernels, {QUALITY_CONFIG} for quality)",
    )
    p.add_argument(
        "--train-steps", type=int, default=65_536, help="env-steps of each train and kernels benchmark run"
    )
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3], help="seeds of the quality benchmark")
    p.set_defaults(func=_cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    take_sigint()  # Ctrl-C stops `dpa up`, `dpa sweep`, ... cleanly, even when started in the background
    parser = build_parser()
    args, extra = parser.parse_known_args(sys.argv[1:] if argv is None else argv)
    if getattr(args, "takes_ros_args", False):
        args.ros_args = extra
    elif extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
