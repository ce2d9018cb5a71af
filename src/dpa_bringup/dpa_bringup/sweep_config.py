"""The `dpa_sweep` section of an experiment file: its seeds and settings, typed.

Its own module, light (no configs of the nodes), so that `dpa --help` builds `dpa sweep`'s
flags from it and `dpa report` reads an experiment's grid without the sweep's machinery.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import yaml

from dpa_msgs_py import contract
from dpa_msgs_py.params import from_flat, load_params, option
from dpa_msgs_py.task_schedule import TaskSchedule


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
        "tasks also trained alone, from scratch, for as long as their first block of the "
        "schedule (setting ref-<task>): the single-task reference runs that `dpa report` "
        "computes forward transfer against",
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


def reference_setting(task: str, schedule: TaskSchedule) -> Setting:
    """`task` alone, from scratch, for as long as its first block of the experiment's schedule.
    ValueError when the schedule has no block of it."""
    learner, sim = contract.LEARNER_NODE.name, contract.SIM_NODE.name
    if not schedule.switches:
        raise ValueError(
            "references need the experiment's switch_every or blocks: a reference run is one block"
        )
    length = schedule.first_length(task)
    if length is None:
        raise ValueError(f"references: no block of the experiment's schedule trains {task!r}")
    alone = {"initial_task": task, "switch_every": 0} | ({"blocks": []} if schedule.explicit else {})
    return Setting(f"ref-{task}", {sim: alone, learner: {"total_env_steps": length}})


def settings_of(sweep: SweepConfig, schedule: TaskSchedule) -> list[Setting]:
    """The sweep's settings in order: fixed weights, adaptive weights, variants, single-task
    references (each as long as its task's first block of `schedule`, the experiment's).
    ValueError for a malformed variant, a name used twice, or a reference without a block."""
    learner = contract.LEARNER_NODE.name
    references = [reference_setting(task, schedule) for task in sweep.references]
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
    from dpa_sim.config import SimConfig  # here: importing dpa_sim loads MuJoCo

    sweep = load_params(SweepConfig, config, contract.SWEEP_SECTION)
    sweep.validate()
    schedule = load_params(SimConfig, config, contract.SIM_NODE.name).schedule()
    return {setting.name: list(sweep.seeds) for setting in settings_of(sweep, schedule)}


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
class SweepRunner:
    """How a sweep's trials are run (the command's choice, not the experiment's)."""

    max_parallel: int | None = option(
        None, "trials at once on the local Ray (default: cores / cores per trial)"
    )
    ray_address: str | None = option(None, "an existing Ray cluster (OUT must be shared storage)")
    serial: bool = option(False, "one trial after another in this process, without Ray")

    def validate(self) -> None:
        if self.max_parallel is not None and self.max_parallel < 1:
            raise ValueError(f"--max-parallel must be >= 1, got {self.max_parallel}")


def load_sweep(config: Path, changes: dict, variants: list[str] | None = None) -> SweepConfig:
    """The file's dpa_sweep section with `changes` (field -> value), only the `variants` named
    (None: all of the file's), validated."""
    sweep = from_flat(SweepConfig, changes, base=load_params(SweepConfig, config, contract.SWEEP_SECTION))
    sweep.variants = chosen_variants(sweep.variants, variants)
    sweep.validate()
    return sweep
