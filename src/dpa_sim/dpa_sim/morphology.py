"""Bodies (tasks) as data: a robot, edits of its model, and the direction it is rewarded for
running in; and the MuJoCo model built from one.

The model is the robot's Gymnasium v5 XML (`dpa_sim.robots`), edited with `mujoco.MjSpec`
before it is compiled, so that mass and inertia follow the new geometry. The edits a body may
make, each naming parts of its robot's model:

* `geoms: {GEOM: {length: f, radius: f}}`: multiply a capsule's half-length and radius. With
  `move_children`, a geom named after its body (HalfCheetah's thighs, shins, feet and torso)
  also pushes its centre and its child bodies outwards by the same factor, so the limb stays
  attached end to end; without it (the BigLeg of Henderson et al.'s gym-extensions, used by
  Kaplanis et al. 2019) nothing is moved and the capsule grows around its centre.
* `masses: {BODY: f}`: multiply a body's mass and inertia (after the model's own mass rules:
  HalfCheetah's XML keeps its total at 14 kg, so longer segments take a larger share of it).
* `joint_ranges: {JOINT: [low, high]}`: in the model file's angle unit (degrees for Hopper,
  Walker2d and Ant, radians for HalfCheetah).
* `gears: {ACTUATOR: g}`: an actuator by its name or, where it has none, its joint's.
* `gravity: [x, y, z]` (m/s^2) and `friction: f` (multiplies every geom's sliding friction).

The bodies every robot ships with (each robot's `vanilla` is Gymnasium's env unchanged) are
data too: `bodies.yaml` beside this module, in the format a `morphology_file` uses.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np
import yaml

from dpa_msgs_py.contract import check_task_name
from dpa_sim.robots import DEFAULT_ROBOT, Robot, robot_named

SHIPPED_FILE = "bodies.yaml"


@dataclass(frozen=True)
class GeomScale:
    length: float = 1.0
    radius: float = 1.0


@dataclass(frozen=True)
class Morphology:
    name: str
    geoms: Mapping[str, GeomScale] = field(default_factory=dict)
    move_children: bool = False
    description: str = ""
    # The objective is part of the task: +1 rewards running forward (+x, Gymnasium's), -1
    # running backward on the same body.
    run_direction: float = 1.0
    robot: str = DEFAULT_ROBOT
    masses: Mapping[str, float] = field(default_factory=dict)
    joint_ranges: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    gears: Mapping[str, float] = field(default_factory=dict)
    gravity: tuple[float, float, float] | None = None
    friction: float = 1.0

    def __post_init__(self) -> None:
        check_task_name(self.name)
        robot_named(self.robot)
        where = f"task {self.name} ({self.robot})"
        if self.run_direction not in (1.0, -1.0):
            raise ValueError(f"{where}: run_direction must be 1 or -1, got {self.run_direction}")
        for geom, scale in self.geoms.items():
            if not (scale.length > 0 and scale.radius > 0):
                raise ValueError(f"{where}: the scales of geom {geom} must be > 0, got {scale}")
        for body, factor in self.masses.items():
            if not factor > 0:
                raise ValueError(f"{where}: the mass factor of body {body} must be > 0, got {factor}")
        for joint, (low, high) in self.joint_ranges.items():
            if not low < high:
                raise ValueError(
                    f"{where}: the range of joint {joint} must have low < high, got {[low, high]}"
                )
        for actuator, gear in self.gears.items():
            if not gear > 0:
                raise ValueError(f"{where}: the gear of actuator {actuator} must be > 0, got {gear}")
        if self.gravity is not None and not (
            len(self.gravity) == 3 and all(math.isfinite(g) for g in self.gravity)
        ):
            raise ValueError(f"{where}: gravity must be three finite numbers, got {self.gravity}")
        if not self.friction > 0:
            raise ValueError(f"{where}: friction must be > 0, got {self.friction}")

    @property
    def robot_spec(self) -> Robot:
        return robot_named(self.robot)


def _morphology(robot: str, name: str, spec: dict) -> Morphology:
    """One body of a YAML file; ValueError (naming it) when it is malformed."""
    try:
        if not isinstance(spec, dict):
            raise TypeError(f"expected a mapping, got {spec!r}")
        known = {
            "description", "run_direction", "geoms", "move_children", "masses", "joint_ranges",
            "gears", "gravity", "friction",
        }  # fmt: skip
        if unknown := sorted(set(spec) - known):
            raise TypeError(f"unknown keys {unknown}; known: {sorted(known)}")
        morphology = Morphology(
            name,
            {geom: GeomScale(**scale) for geom, scale in (spec.get("geoms") or {}).items()},
            move_children=bool(spec.get("move_children", False)),
            description=str(spec.get("description", "")),
            run_direction=float(spec.get("run_direction", 1.0)),
            robot=robot,
            masses={body: float(f) for body, f in (spec.get("masses") or {}).items()},
            joint_ranges={j: (float(r[0]), float(r[1])) for j, r in (spec.get("joint_ranges") or {}).items()},
            gears={a: float(g) for a, g in (spec.get("gears") or {}).items()},
            gravity=tuple(float(g) for g in spec["gravity"]) if spec.get("gravity") is not None else None,
            friction=float(spec.get("friction", 1.0)),
        )
    except (TypeError, AttributeError, ValueError, IndexError, KeyError) as err:
        raise ValueError(f"task {name!r} ({robot}) is malformed: {err}") from err
    check_parts(morphology)
    return morphology


def parse_bodies(doc: object, source: str) -> dict[str, dict[str, Morphology]]:
    """`bodies: {ROBOT: {NAME: {edits}}}` -> robot -> name -> Morphology; ValueError naming
    `source` and what is wrong."""
    if doc is None:
        return {}
    if isinstance(doc, dict) and set(doc) == {"morphologies"}:
        doc = _bodies_of_cheetah_format(doc["morphologies"], source)
    if not isinstance(doc, dict) or not isinstance(doc.get("bodies", {}), dict):
        raise ValueError(f"{source}: expected a mapping 'bodies: {{ROBOT: {{NAME: {{...}}}}}}'")
    if unknown := sorted(set(doc) - {"bodies"}):
        raise ValueError(f"{source}: unknown top-level keys {unknown}; expected 'bodies'")
    out: dict[str, dict[str, Morphology]] = {}
    for robot, bodies in (doc.get("bodies") or {}).items():
        try:
            robot_named(robot)
            if not isinstance(bodies, dict):
                raise ValueError(f"the bodies of {robot} must be a mapping NAME: {{...}}")
            out[robot] = {name: _morphology(robot, name, spec or {}) for name, spec in bodies.items()}
        except ValueError as err:
            raise ValueError(f"{source}: {err}") from err
    return out


def _bodies_of_cheetah_format(bodies: object, source: str) -> dict:
    """A file of the format before robots (`morphologies: {NAME: {segments: ...}}`, cheetah
    bodies only, what runs archived before then read) as today's: its segments were the
    cheetah's geoms, scaled the same way."""
    if not isinstance(bodies, dict) or not all(isinstance(spec, dict) for spec in bodies.values()):
        raise ValueError(f"{source}: expected a mapping 'morphologies: {{NAME: {{...}}}}'")
    renamed = {
        name: {("geoms" if key == "segments" else key): value for key, value in spec.items()}
        for name, spec in bodies.items()
    }
    return {"bodies": {DEFAULT_ROBOT: renamed}}


def load_morphologies(path: str | Path) -> dict[str, dict[str, Morphology]]:
    """The bodies of a YAML file (see `parse_bodies`), robot -> name -> Morphology."""
    try:
        with open(path, encoding="utf-8") as f:
            doc = yaml.safe_load(f)
    except (OSError, yaml.YAMLError) as err:
        raise ValueError(f"{path}: cannot be read as YAML: {err}") from err
    return parse_bodies(doc, str(path))


@functools.cache
def shipped_bodies() -> dict[str, dict[str, Morphology]]:
    """The bodies every install has (`bodies.yaml`), robot -> name -> Morphology; read once."""
    text = resources.files("dpa_sim").joinpath(SHIPPED_FILE).read_text(encoding="utf-8")
    return parse_bodies(yaml.safe_load(text), SHIPPED_FILE)


def shipped(name: str, robot: str = DEFAULT_ROBOT) -> Morphology:
    """A body every install has (`bodies.yaml`), e.g. shipped("vanilla", "hopper")."""
    return resolve_morphologies([name], robot=robot)[name]


def resolve_morphologies(
    names: list[str], morphology_file: str = "", robot: str = DEFAULT_ROBOT
) -> dict[str, Morphology]:
    """The bodies of `robot` for the given task names, from the shipped ones and an optional
    YAML file (which may add bodies or replace shipped ones). A run's tasks share its robot."""
    known = dict(shipped_bodies().get(robot_named(robot).name, {}))
    if morphology_file:
        known.update(load_morphologies(morphology_file).get(robot, {}))
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"unknown task/morphology {unknown} of robot {robot}; known: {sorted(known)}")
    return {n: known[n] for n in names}


# --- the model ------------------------------------------------------------------------------


def _names(items) -> list[str]:
    return sorted(item.name for item in items if item.name)


def _actuator(spec: mujoco.MjSpec, name: str) -> mujoco.MjsActuator | None:
    """An actuator by its name, or by its joint's where it has none (Gymnasium's Hopper)."""
    for actuator in spec.actuators:
        if actuator.name == name or (not actuator.name and actuator.target == name):
            return actuator
    return None


def check_parts(morphology: Morphology, spec: mujoco.MjSpec | None = None) -> None:
    """ValueError naming the task, the part and the robot's parts of that kind, when an edit
    names a part the robot's model (`spec`, or its file) lacks."""
    if spec is None:
        spec = mujoco.MjSpec.from_file(str(morphology.robot_spec.model_file))
    bodies = [b for b in _names(spec.bodies) if b != "world"]
    kinds = (
        ("geom", "geoms", morphology.geoms, _names(spec.geoms)),
        ("body", "bodies", morphology.masses, bodies),
        ("joint", "joints", morphology.joint_ranges, _names(spec.joints)),
        ("actuator", "actuators", morphology.gears, sorted(a.name or a.target for a in spec.actuators)),
    )
    for kind, kinds_, edits, known in kinds:
        for name in edits:
            if name not in known:
                raise ValueError(
                    f"task {morphology.name} ({morphology.robot}): no {kind} {name!r}; "
                    f"the robot's {kinds_}: {known}"
                )
    if morphology.move_children:
        lonely = [g for g in morphology.geoms if g not in bodies]
        if lonely:
            raise ValueError(
                f"task {morphology.name} ({morphology.robot}): move_children needs geoms named after "
                f"their bodies, and {lonely} are not bodies; the robot's bodies: {_names(spec.bodies)}"
            )


def _scale_geom(spec: mujoco.MjSpec, name: str, scale: GeomScale, move_children: bool) -> None:
    geom = spec.geom(name)
    if np.isnan(geom.fromto[0]):
        geom.size = geom.size * np.array([scale.radius, scale.length, 1.0])
    else:  # a capsule given by its end points: stretch them about the middle
        a, b = np.array(geom.fromto[:3]), np.array(geom.fromto[3:])
        mid = (a + b) / 2
        geom.fromto = np.concatenate([mid + (a - mid) * scale.length, mid + (b - mid) * scale.length])
        geom.size = geom.size * np.array([scale.radius, 1.0, 1.0])
    # HalfCheetah's head is a second geom of the torso's body: it moves nothing
    if move_children and spec.body(name) is not None:
        geom.pos = geom.pos * scale.length
        for child in spec.body(name).bodies:
            child.pos = child.pos * scale.length


def build_model(morphology: Morphology) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(str(morphology.robot_spec.model_file))
    check_parts(morphology, spec)
    for name, scale in morphology.geoms.items():
        _scale_geom(spec, name, scale, morphology.move_children)
    for name, (low, high) in morphology.joint_ranges.items():
        spec.joint(name).range = [low, high]
    for name, gear in morphology.gears.items():
        actuator = _actuator(spec, name)
        actuator.gear = [gear, *actuator.gear[1:]]
    if morphology.gravity is not None:
        spec.option.gravity = list(morphology.gravity)
    if morphology.friction != 1.0:
        for geom in spec.geoms:
            geom.friction = [geom.friction[0] * morphology.friction, *geom.friction[1:]]
    # Gymnasium's HalfCheetah XML asks for settotalmass, which MuJoCo 4 deprecates (with a
    # warning and a MUJOCO_LOG.TXT in the working directory). Scaling after compiling, as
    # MuJoCo advises, gives a model identical to Gymnasium's, array for array.
    total_mass = spec.compiler.settotalmass
    spec.compiler.settotalmass = -1
    model = spec.compile()
    if total_mass > 0:
        mujoco.mj_setTotalmass(model, total_mass)
    for name, factor in morphology.masses.items():
        body = model.body(name).id
        model.body_mass[body] *= factor
        model.body_inertia[body] *= factor
    if total_mass > 0 or morphology.masses:
        mujoco.mj_setConst(model, mujoco.MjData(model))
    return model
