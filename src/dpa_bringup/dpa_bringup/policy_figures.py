"""What `dpa report` shows of an experiment's final policies: seed 1's, frames across one
deterministic episode on each task, a row per (setting, task), as `<EXPERIMENT>_policies.png`.

The policies are the archive's (`policy.safetensors`, which `dpa archive` keeps of the runs
that saved one); a setting whose seed-1 run has none is named as such, and the report is
written all the same. The episode is the evaluator's (the run's reward shaping, no cut at a
flip) from reset seed 0, so the figure is the same wherever the archive is.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image

from dpa_msgs_py import contract

SEED_CELL = "seed-1"
COLUMNS = 6  # frames per row, evenly spread over the episode


def policy_figures(
    out: Path, warn: Callable[[str], None] = print
) -> Callable[[str, Path, list[str]], list[str]]:
    """The report's hook (dpa_analysis.results.PolicyFigures) writing its figures into `out`."""

    def figures(experiment: str, folder: Path, settings: list[str]) -> list[str]:
        if not settings:
            return []
        cells = {s: folder / s / SEED_CELL for s in settings}
        kept = {s: c for s, c in cells.items() if (c / contract.POLICY_FILE).is_file()}
        missing = [s for s in settings if s not in kept]
        lines = [f"Final policies of {SEED_CELL} ({', '.join(settings)}):", ""]
        if kept:
            from dpa_sim.rendering import RenderError

            name = f"{experiment}_policies.png"
            try:
                caption = write_strip(kept, out / name)
                lines += [f"![the final policies]({name})", "", caption]
            except RenderError as err:
                warn(f"dpa report: no figure of {experiment}'s final policies: {err}")
                lines += ["no figure: this machine could not render."]
        if missing:
            lines.append(
                f"{', '.join(missing)}: no final policy archived (runs archived before runs kept one); "
                f"`dpa watch ARCHIVE/<setting>/{SEED_CELL} --task TASK --out FILE` plays one that is."
            )
        return lines

    return figures


def write_strip(cells: dict[str, Path], path: Path) -> str:
    """The rows of frames of each cell's policy on each of its run's tasks, as a PNG; its caption."""
    from dpa_evaluator.episode_video import record_episode
    from dpa_evaluator.policy_source import PolicySourceError, load_policy
    from dpa_sim.morphology import resolve_morphologies

    rows, labels = [], []
    for setting, cell in cells.items():
        source = load_policy(cell)
        flip = dataclasses.replace(source.sim.flip, terminate_on_flip=False)
        try:
            bodies = resolve_morphologies(
                list(source.sim.tasks), source.sim.morphology_file, source.sim.robot
            )
        except ValueError as err:  # its morphology file (the archive's copy) damaged or gone
            raise PolicySourceError(f"{cell}: the run's bodies do not read ({err})") from None
        for task, body in bodies.items():
            shown = record_episode(
                source.policy, body, 0, flip, source.sim.max_episode_steps, size=(160, 120)
            )
            picks = np.linspace(0, len(shown.frames) - 1, COLUMNS).round().astype(int)
            rows.append(np.concatenate([shown.frames[i] for i in picks], axis=1))
            labels.append(f"{setting} on {task} (return {shown.episode.episode_return:.0f})")
    Image.fromarray(np.concatenate(rows, axis=0)).save(path, optimize=True)
    columns = f"{COLUMNS} moments from the first step to the last"
    return f"Rows, top to bottom: {'; '.join(labels)}. Columns: {columns}."
