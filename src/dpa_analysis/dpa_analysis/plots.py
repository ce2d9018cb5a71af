"""The figures of `dpa analyse`: returns.png and flips.png (matplotlib, Agg, PNG files).

returns.png is the seed paper's Fig. 4 for any number of runs: each episode's unshaped return
(dots; x for an episode cut short by a switch) and a rolling mean of the complete episodes
(line, restarted in every task block so a switch's drop stays sharp), one colour per run; the
ground-truth task blocks shaded; every detected task change as a vertical line in the run's
colour, one line style per detector method. With
learner stats, a lower panel shows the KL to the anchor and lambda per PPO update.

flips.png: flip (v) and recovery (^) events per env over env-steps, and below it the share of
flipped episodes in each block, one bar per run.

Figures are built on `matplotlib.figure.Figure` (Agg canvas), never pyplot: no global
backend state, no display needed, nothing left open.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from dpa_analysis.bag_reading import RunData
from dpa_analysis.continual_metrics import RunEvaluation
from dpa_analysis.metrics import Analysis, Block, RunSummary, complete_episode, group_blocks
from dpa_analysis.over_runs import Estimate
from dpa_analysis.result_records import ExperimentResult
from dpa_msgs_py.records import FLIP

RUN_COLOURS = (
    "tab:blue",
    "tab:orange",
    "tab:green",
    "tab:red",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:gray",
    "tab:olive",
    "tab:cyan",
)
TASK_COLOURS = ("#9ecae1", "#fdae6b", "#a1d99b", "#bcbddc", "#fdd0a2", "#c7e9c0")
METHOD_STYLES = ("--", ":", "-.", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 3)), (0, (8, 2)))
DPI = 120


def run_colour(i: int) -> str:
    return RUN_COLOURS[i % len(RUN_COLOURS)]


def _task_colours(summaries: Sequence[RunSummary]) -> dict[str, str]:
    tasks = dict.fromkeys(b.task for s in summaries for b in s.blocks)
    return {t: TASK_COLOURS[i % len(TASK_COLOURS)] for i, t in enumerate(tasks)}


def _shading_blocks(summaries: Sequence[RunSummary]) -> tuple[list[Block], str]:
    """The blocks to shade: the first run's; a note when the runs switched at other points."""
    shaded = next((s.blocks for s in summaries if s.blocks), [])
    same = all(
        [(b.task, b.start_env_steps) for b in s.blocks] == [(b.task, b.start_env_steps) for b in shaded]
        for s in summaries
        if s.blocks
    )
    return shaded, "" if same else f" (blocks shaded: {summaries[0].name}; the runs switched elsewhere)"


def _shade(ax, blocks: Sequence[Block], colours: dict[str, str]) -> None:
    for b in blocks:
        ax.axvspan(b.start_env_steps, b.end_env_steps, color=colours[b.task], alpha=0.35, lw=0, zorder=0)


def rolling_mean_by_block(values: np.ndarray, block_sizes: Sequence[int], window: int) -> np.ndarray:
    """Trailing mean over up to `window` values, restarted at every block boundary."""
    out = np.empty(len(values))
    start = 0
    for size in block_sizes:
        part = values[start : start + size]
        csum = np.concatenate([[0.0], np.cumsum(part)])
        idx = np.arange(1, size + 1)
        lo = np.maximum(idx - window, 0)
        out[start : start + size] = (csum[idx] - csum[lo]) / (idx - lo)
        start += size
    return out


def _no_data(ax, what: str) -> None:
    ax.text(0.5, 0.5, what, ha="center", va="center", transform=ax.transAxes, color="gray")


def _plot_episodes(ax, run: RunData, colour: str, rolling: int) -> bool:
    """A run's episode returns as dots and their rolling mean per block; whether any was cut."""
    longest = max((e.length for e in run.episodes), default=0)
    cut = [e for e in run.episodes if not complete_episode(e, longest)]
    if cut:  # shown, but not in the mean: a partial return is not comparable
        x, y = [e.env_steps for e in cut], [e.unshaped_return for e in cut]
        ax.scatter(x, y, s=12, marker="x", color=colour, alpha=0.35, lw=0.8, zorder=2)
    groups = [
        g for g in ([e for e in g if complete_episode(e, longest)] for g in group_blocks(run.episodes)) if g
    ]
    episodes = [e for g in groups for e in g]
    if episodes:
        x = np.array([e.env_steps for e in episodes], dtype=float)
        y = np.array([e.unshaped_return for e in episodes], dtype=float)
        ax.scatter(x, y, s=5, color=colour, alpha=0.25, lw=0, zorder=2)
        smooth = rolling_mean_by_block(y, [len(g) for g in groups], rolling)
        start = 0
        for g in groups:  # one line per block: no line drawn across a switch
            ax.plot(x[start : start + len(g)], smooth[start : start + len(g)], color=colour, lw=1.8, zorder=3)
            start += len(g)
    return bool(cut)


def _plot_learner_stats(ax_kl, runs: Sequence[RunData]) -> None:
    """The lower panel: the KL to the anchor (left axis) and lambda (right) per PPO update."""
    ax_lam = ax_kl.twinx()
    for i, run in enumerate(runs):
        for axis, key, ls in ((ax_kl, "kl_anchor", "-"), (ax_lam, "anchor_lambda", "--")):
            points = [(r.env_steps, v) for r in run.stats if (v := getattr(r, key)) is not None]
            if points:
                axis.plot(*zip(*points), color=run_colour(i), ls=ls, lw=1.2)
    ax_kl.set_ylabel("KL to anchor (—)")
    ax_lam.set_ylabel("lambda (- -)")
    ax_kl.grid(alpha=0.3)
    ax_kl.set_xlabel("env-steps")


def plot_returns(
    runs: Sequence[RunData], summaries: Sequence[RunSummary], path: Path, rolling: int = 20
) -> Path:
    with_stats = any(r.stats for r in runs)
    fig = Figure(figsize=(12, 7.5 if with_stats else 5.5), layout="constrained")
    if with_stats:
        ax, ax_kl = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1))
    else:
        ax, ax_kl = fig.subplots(1, 1), None
    colours = _task_colours(summaries)
    blocks, note = _shading_blocks(summaries)
    _shade(ax, blocks, colours)
    methods = sorted({c.method for r in runs for c in r.changes})
    styles = {m: METHOD_STYLES[i % len(METHOD_STYLES)] for i, m in enumerate(methods)}

    handles, any_cut = [], False
    for i, run in enumerate(runs):
        colour = run_colour(i)
        any_cut |= _plot_episodes(ax, run, colour, rolling)
        for change in run.changes:
            ax.axvline(change.env_steps, color=colour, ls=styles[change.method], lw=1.2, alpha=0.9, zorder=4)
        handles.append(Line2D([], [], color=colour, lw=1.8, label=f"{run.name} (rolling mean of {rolling})"))
    if any_cut:
        handles.append(Line2D([], [], ls="", marker="x", color="gray", label="episode cut by a switch"))
    handles += [Line2D([], [], color="black", ls=styles[m], lw=1.2, label=f"detected: {m}") for m in methods]
    handles += [Patch(color=c, alpha=0.35, label=f"task {t}") for t, c in colours.items()]
    if not any(r.episodes for r in runs):
        _no_data(ax, "no episode summaries recorded")
    ax.set_ylabel("episode return (unshaped)")
    ax.set_title("Return per episode over env-steps, task blocks shaded" + note)
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    ax.grid(alpha=0.3)

    if ax_kl is not None:
        _shade(ax_kl, blocks, colours)
        _plot_learner_stats(ax_kl, runs)
    else:
        ax.set_xlabel("env-steps")
    fig.savefig(path, dpi=DPI)
    return path


def _plot_block_flip_shares(ax, summaries: Sequence[RunSummary]) -> None:
    """The share of flipped episodes in each block: one bar per run, side by side."""
    for i, summary in enumerate(summaries):
        n = len(summaries)
        for b in summary.blocks:
            width = (b.end_env_steps - b.start_env_steps) / n
            ax.bar(
                b.start_env_steps + (i + 0.5) * width,
                100 * b.flipped_share,
                width=0.9 * width,
                color=run_colour(i),
                alpha=0.85,
                zorder=3,
            )
    if not any(s.blocks for s in summaries):
        _no_data(ax, "no episode summaries recorded")


def plot_flips(runs: Sequence[RunData], summaries: Sequence[RunSummary], path: Path) -> Path:
    fig = Figure(figsize=(12, 6.5), layout="constrained")
    ax_events, ax_share = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    colours = _task_colours(summaries)
    blocks, note = _shading_blocks(summaries)
    _shade(ax_events, blocks, colours)
    _shade(ax_share, blocks, colours)

    offset = 0.6 / max(len(runs), 1)  # runs side by side on each env's row
    handles = []
    for i, run in enumerate(runs):
        colour = run_colour(i)
        for kind, marker in ((FLIP, "v"), ("recovery", "^")):
            events = [f for f in run.flips if f.kind == kind]
            shift = (i - (len(runs) - 1) / 2) * offset
            if events:
                ax_events.scatter(
                    [f.env_steps for f in events],
                    [f.env + shift for f in events],
                    marker=marker,
                    s=28,
                    color=colour,
                    alpha=0.8 if kind == FLIP else 0.5,
                    zorder=3,
                )
        handles.append(Patch(color=colour, label=run.name))
    handles += [
        Line2D([], [], ls="", marker="v", color="black", label="flip"),
        Line2D([], [], ls="", marker="^", color="black", label="recovery"),
    ]
    if not any(r.flips for r in runs):
        _no_data(ax_events, "no flip events recorded")
    ax_events.set_ylabel("env")
    envs = sorted({f.env for r in runs for f in r.flips} | {e.env for r in runs for e in r.episodes})
    if 0 < len(envs) <= 32:
        ax_events.set_yticks(envs)  # one row per env
        ax_events.set_ylim(envs[0] - 0.6, envs[-1] + 0.6)
    else:
        ax_events.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax_events.set_title("Flip events per env, task blocks shaded" + note)
    ax_events.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    ax_events.grid(alpha=0.3)

    _plot_block_flip_shares(ax_share, summaries)
    ax_share.set_ylabel("flipped episodes (%)")
    ax_share.set_xlabel("env-steps")
    ax_share.grid(alpha=0.3, axis="y")
    ax_share.legend(
        handles=[Patch(color=c, alpha=0.35, label=f"task {t}") for t, c in colours.items()],
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize="small",
    )
    fig.savefig(path, dpi=DPI)
    return path


EVAL_STYLES = ("-", "--", ":", "-.")


def _mean_with_band(
    ax, points: Sequence[tuple[int, Estimate]], colour: str, band_alpha: float, **line
) -> None:
    """The mean over runs as a line and, where every point has a CI, the CI as a band."""
    t = [x for x, _ in points]
    ax.plot(t, [e.mean for _, e in points], color=colour, **line)
    if all(e.ci_low is not None for _, e in points):
        ax.fill_between(
            t,
            [e.ci_low for _, e in points],
            [e.ci_high for _, e in points],
            color=colour,
            alpha=band_alpha,
            lw=0,
        )


def plot_evaluation(analysis: Analysis, path: Path) -> Path:
    """eval.png: p_i(t) of every task over training env-steps, task blocks shaded. One run:
    a line per task; several: the mean over runs with its 95 % bootstrap CI as a band."""
    fig = Figure(figsize=(12, 5.5), layout="constrained")
    ax = fig.subplots(1, 1)
    colours = _task_colours(analysis.runs)
    blocks, note = _shading_blocks(analysis.runs)
    _shade(ax, blocks, colours)
    tasks = list(dict.fromkeys(t for r in analysis.evaluation for t in r.curves))
    handles = [
        Patch(color=colours[b], alpha=0.35, label=f"training {b}")
        for b in dict.fromkeys(b.task for b in blocks)
    ]
    band = analysis.evaluation_across_runs
    for k, task in enumerate(tasks):
        style = EVAL_STYLES[k % len(EVAL_STYLES)]
        if band is None:
            (run,) = analysis.evaluation
            t, p = zip(*run.curves[task])
            ax.plot(t, p, ls=style, marker="o", ms=3, color="black", lw=1.6)
        else:
            _mean_with_band(ax, band.curves[task], "black", 0.15, ls=style, lw=1.6)
        handles.append(Line2D([], [], ls=style, color="black", label=f"evaluated on {task}"))
    runs = (
        f"{len(analysis.evaluation)} runs, mean and 95 % bootstrap CI"
        if band
        else analysis.evaluation[0].name
    )
    ax.set_title(f"Evaluated return of every task (deterministic policy), task blocks shaded ({runs}){note}")
    ax.set_xlabel("training env-steps")
    ax.set_ylabel("evaluated return (unshaped)")
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=DPI)
    return path


def _task_panels(tasks: Sequence[str], blocks: Sequence[tuple[str, int]], total: int) -> tuple[Figure, list]:
    """A figure with a panel per task, the blocks that train the panel's task shaded."""
    ends = [start for _, start in blocks[1:]] + [total]
    fig = Figure(figsize=(12, 3.2 * len(tasks) + 0.8), layout="constrained")
    axes = list(fig.subplots(len(tasks), 1, sharex=True, squeeze=False)[:, 0])
    for k, (ax, task) in enumerate(zip(axes, tasks)):
        for (trained, start), end in zip(blocks, ends):
            if trained == task:
                ax.axvspan(start, end, color=TASK_COLOURS[k % len(TASK_COLOURS)], alpha=0.35, lw=0)
        ax.set_ylabel(f"return on {task}")
        ax.set_title(f"evaluated on {task} (shaded: blocks that train {task})", fontsize="medium")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("training env-steps")
    return fig, axes


def plot_settings(result: ExperimentResult, title: str, path: Path) -> Path:
    """An experiment's evaluated returns: a panel per task, a line per setting (mean over
    seeds, 95 % bootstrap CI band), the blocks that train the panel's task shaded."""
    tasks, total = result.protocol.tasks, result.protocol.total_env_steps
    blocks = result.protocol.schedule.blocks_until(total) if result.protocol.switches else []
    fig, axes = _task_panels(tasks, blocks, total)
    for ax, task in zip(axes, tasks):
        for i, (name, setting) in enumerate(result.settings.items()):
            if points := setting.curves.get(task, []):
                label = f"{name} (n={len(setting.seeds)})"
                _mean_with_band(ax, points, run_colour(i), 0.18, lw=1.5, label=label)
    axes[0].legend(loc="lower right", fontsize="small")
    fig.suptitle(f"{title}: evaluated return per task, mean over seeds and 95 % bootstrap CI")
    fig.savefig(path, dpi=DPI)
    return path


def plot_runs(
    runs: dict[str, RunEvaluation], blocks: Sequence[tuple[str, int]], total: int, title: str, path: Path
) -> Path:
    """One run per setting side by side: a panel per task, a line per run, the blocks that
    train the panel's task shaded."""
    tasks = list(dict.fromkeys(task for run in runs.values() for task in run.curves))
    fig, axes = _task_panels(tasks, blocks, total)
    for ax, task in zip(axes, tasks):
        for i, (name, run) in enumerate(runs.items()):
            if curve := run.curves.get(task):
                ax.plot(*zip(*curve), color=run_colour(i), lw=1.5, marker=".", label=name)
    axes[0].legend(loc="lower right", fontsize="small")
    fig.suptitle(f"{title}: evaluated return per task")
    fig.savefig(path, dpi=DPI)
    return path
