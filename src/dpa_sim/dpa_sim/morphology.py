"""Cheetah morphologies (a task: a body, and the direction it is rewarded for running in)
as data, and the MuJoCo model built from one.

The model is Gymnasium's own `half_cheetah.xml`, edited with `mujoco.MjSpec` before it is
compiled, so that mass and inertia follow the new geometry (the total mass stays 14 kg, as
the XML's `settotalmass` says; longer segments take a larger share of it).

A morphology scales the capsule of any segment: `length` multiplies its half-length,
`radius` its radius. With `move_children`, a segment that carries its body's name (a thigh,
shin or foot, or the torso) also pushes its centre and its child bodies outwards by the
same factor, so the limb stays attached end to end; without it (the BigLeg of Henderson et
al.'s gym-extensions, used by Kaplanis et al. 2019) nothing is moved and the capsule grows
around its centre.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium
import mujoco
import numpy as np
import yaml

from dpa_msgs_py.contract import check_task_name

GYMNASIUM_CHEETAH_XML = Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / "half_cheetah.xml"
SEGMENTS = ("torso", "head", "bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot")


@dataclass(frozen=True)
class SegmentScale:
    length: float = 1.0
    radius: float = 1.0


@dataclass(frozen=True)
class Morphology:
    name: str
    segments: Mapping[str, SegmentScale] = field(default_factory=dict)
    move_children: bool = False
    description: str = ""
    # The objective is part of the task: +1 rewards running forward (+x, Gymnasium's
    # HalfCheetah), -1 running backward on the same body.
    run_direction: float = 1.0

    def __post_init__(self) -> None:
        check_task_name(self.name)
        if self.run_direction not in (1.0, -1.0):
            raise ValueError(
                f"morphology {self.name}: run_direction must be 1 or -1, got {self.run_direction}"
            )
        unknown = set(self.segments) - set(SEGMENTS)
        if unknown:
            raise ValueError(f"morphology {self.name}: unknown segments {sorted(unknown)}; known: {SEGMENTS}")
        for seg, scale in self.segments.items():
            if not (scale.length > 0 and scale.radius > 0):
                raise ValueError(f"morphology {self.name}: scales of {seg} must be > 0, got {scale}")


_BIG_SHIN = SegmentScale(length=1.25, radius=1.25)
PRESETS: dict[str, Morphology] = {
    "vanilla": Morphology("vanilla", description="Gymnasium HalfCheetah-v5, unchanged"),
    "bigleg": Morphology(
        "bigleg",
        {"bshin": _BIG_SHIN, "fshin": _BIG_SHIN},
        description="gym-extensions HalfCheetahBigLeg: shin capsules x1.25, nothing moved",
    ),
}


def load_morphologies(path: str | Path) -> dict[str, Morphology]:
    """Morphologies from a YAML file: `morphologies: {name: {segments: {bshin: {length: ..}}}}`."""
    with open(path, encoding="utf-8") as f:
        doc = yaml.safe_load(f) or {}
    out: dict[str, Morphology] = {}
    for name, spec in (doc.get("morphologies") or {}).items():
        try:
            segments = {seg: SegmentScale(**scale) for seg, scale in (spec.get("segments") or {}).items()}
            out[name] = Morphology(
                name,
                segments,
                move_children=bool(spec.get("move_children", False)),
                description=str(spec.get("description", "")),
                run_direction=float(spec.get("run_direction", 1.0)),
            )
        except (TypeError, AttributeError, ValueError) as err:
            raise ValueError(f"{path}: morphology {name!r} is malformed: {err}") from err
    return out


def resolve_morphologies(names: list[str], morphology_file: str = "") -> dict[str, Morphology]:
    """The morphologies for the given task names, from the presets and an optional YAML file."""
    known = dict(PRESETS)
    if morphology_file:
        known.update(load_morphologies(morphology_file))
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"unknown task/morphology {unknown}; known: {sorted(known)}")
    return {n: known[n] for n in names}


def _scale_segment(spec: mujoco.MjSpec, name: str, scale: SegmentScale, move_children: bool) -> None:
    geom = spec.geom(name)
    if np.isnan(geom.fromto[0]):
        geom.size = geom.size * np.array([scale.radius, scale.length, 1.0])
    else:  # a capsule given by its end points (the torso): stretch them about the middle
        a, b = np.array(geom.fromto[:3]), np.array(geom.fromto[3:])
        mid = (a + b) / 2
        geom.fromto = np.concatenate([mid + (a - mid) * scale.length, mid + (b - mid) * scale.length])
        geom.size = geom.size * np.array([scale.radius, 1.0, 1.0])
    if move_children and name != "head":  # every other segment carries its body's name
        geom.pos = geom.pos * scale.length
        for child in spec.body(name).bodies:
            child.pos = child.pos * scale.length


def build_model(morphology: Morphology) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(str(GYMNASIUM_CHEETAH_XML))
    for name, scale in morphology.segments.items():
        _scale_segment(spec, name, scale, morphology.move_children)
    # Gymnasium's XML asks for settotalmass, which MuJoCo 4 deprecates (with a warning and a
    # MUJOCO_LOG.TXT in the working directory). Scaling after compiling, as MuJoCo advises,
    # gives a model identical to Gymnasium's, array for array.
    total_mass = spec.compiler.settotalmass
    spec.compiler.settotalmass = -1
    model = spec.compile()
    if total_mass > 0:
        mujoco.mj_setTotalmass(model, total_mass)
        mujoco.mj_setConst(model, mujoco.MjData(model))
    return model
