"""The commands on finished runs: `dpa analyse` (bags), `dpa archive`, `dpa recheck`, `dpa report`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dpa_bringup.commands import Subparsers, error
from dpa_msgs_py.contract import RECHECK_STEPS


def _report(args: argparse.Namespace) -> int:
    """0: written; 2: an EXPERIMENT is malformed, holds no finished run or a run whose files
    cannot be read (nothing written)."""
    from dpa_analysis.results import ExperimentSpec, NotAnExperiment, write_results
    from dpa_bringup.policy_figures import policy_figures
    from dpa_bringup.sweep_config import SweepConfig, planned_runs
    from dpa_evaluator.policy_source import PolicySourceError
    from dpa_msgs_py.contract import SWEEP_SECTION
    from dpa_msgs_py.params import ConfigError, load_params
    from dpa_msgs_py.record_log import RecordLogError
    from dpa_runtime.state_file import StateFileError

    specs = []
    for item in args.experiments:
        name, sep, rest = item.partition("=")
        folder, _, config = rest.partition("=")
        if not sep or not name or not Path(folder).is_dir():
            return error("report", f"{item!r}: expected NAME=FOLDER[=CONFIG] with FOLDER a sweep's --out")
        try:  # the experiment file names the setting the others are compared with, and its grid
            sweep = load_params(SweepConfig, config or None, SWEEP_SECTION)
            planned = planned_runs(config) if config else None
        except ConfigError as err:  # it names the file
            return error("report", err)
        except ValueError as err:  # a sweep section that `dpa sweep` would refuse
            return error("report", f"{config}: {err}")
        specs.append(ExperimentSpec(name, Path(folder), config, sweep.baseline, planned, sweep.choose))
    notes = ""
    if args.notes:
        try:
            notes = Path(args.notes).read_text()
        except OSError as err:
            return error("report", err)
    command = "dpa report " + " ".join(args.experiments) + f" --out {args.out}"
    command += f" --notes {args.notes}" if args.notes else ""
    try:
        figures = policy_figures(Path(args.out), lambda text: print(text, file=sys.stderr))
        readme = write_results(specs, Path(args.out), command, notes, figures)
    except (NotAnExperiment, StateFileError, RecordLogError, PolicySourceError) as err:  # each names the file
        return error("report", f"{err}: restore the file from the archive's history, or leave its run out")
    print(f"dpa report: {readme} (and results.json, the figures)")
    return 0


def _archive(args: argparse.Namespace) -> int:
    """0: every finished run archived or already there with the same numbers; 1: some run
    differs from its archived copy, or has a file that cannot be read (left out, the others
    archived); 2: SWEEP is not a sweep's folder or ARCHIVE cannot be written."""
    from dpa_analysis.run_archive import ArchiveError, archive_sweep

    try:
        outcome = archive_sweep(Path(args.sweep), Path(args.archive))
    except ArchiveError as err:
        return error("archive", err)
    for label, names in (
        ("added", outcome.added),
        ("already archived, the same numbers", outcome.same),
        ("added to an archived run (the same numbers)", outcome.completed),
        ("not finished, left out", outcome.unfinished),
        ("DIFFERENT numbers from the archived run, left out", outcome.differ),
        ("cannot be read, left out", outcome.unreadable),
    ):
        if names:
            print(f"dpa archive: {label}: {', '.join(names)}")
    return 1 if outcome.differ or outcome.unreadable else 0


def _recheck(args: argparse.Namespace) -> int:
    """0: every cell checked gave its archived evaluations; 1: some did not (or made none to
    compare); 2: no such archive or cell, or a rerun failed."""
    from dpa_bringup.recheck import RecheckError, recheck

    if args.steps < 1:
        return error("recheck", "--steps must be >= 1")
    try:
        checks = recheck(
            Path(args.archive), args.cells, args.steps, lambda c: print(f"dpa recheck: {c.line()}")
        )
    except RecheckError as err:
        return error("recheck", err)
    same = sum(c.same for c in checks)
    print(
        f"dpa recheck: {same} of {len(checks)} cells gave their archived numbers "
        f"(their first {args.steps} env-steps, or all of a shorter run)"
    )
    return 0 if same == len(checks) else 1


def _analyse(args: argparse.Namespace) -> int:
    """0: written; 1: written, but no run had an episode; 2: a BAG could not be opened (nothing written)."""
    from dpa_analysis import NotABag, analyse_bags, write_report
    from dpa_analysis.report import read_line

    if args.rolling < 1:
        return error("analyse", "--rolling must be >= 1")
    paths = [Path(b) for b in args.bags]
    out = Path(args.out) if args.out else (paths[0] / "analysis" if len(paths) == 1 else Path("analysis"))
    try:
        analysis = analyse_bags(paths, window=args.window, references=args.reference)
    except (NotABag, ValueError) as err:
        return error("analyse", err)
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


def register(sub: Subparsers) -> None:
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
    p.set_defaults(func=_archive)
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
    p.set_defaults(func=_recheck)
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
    p.set_defaults(func=_report)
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
    p.set_defaults(func=_analyse)
