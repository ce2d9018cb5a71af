"""Bodies as data: every shipped body builds, each kind of edit changes the compiled model as
asked and nothing else, and a bad body file is refused with the task, the part and the parts."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from dpa_sim.morphology import (
    GeomScale,
    Morphology,
    build_model,
    load_morphologies,
    resolve_morphologies,
    shipped,
    shipped_bodies,
)
from dpa_sim.robots import ROBOTS


def geom_table(model):
    return {
        model.geom(i).name: (model.geom_size[i].copy(), model.geom_pos[i].copy()) for i in range(model.ngeom)
    }


def test_every_robot_ships_a_vanilla_body_that_is_its_gymnasium_model_and_two_more():
    for robot, bodies in shipped_bodies().items():
        assert "vanilla" in bodies and len(bodies) >= (2 if robot == "halfcheetah" else 3), robot
        ours = build_model(bodies["vanilla"])
        ref = mujoco.MjModel.from_xml_path(str(ROBOTS[robot].model_file))
        if robot != "halfcheetah":  # HalfCheetah's total-mass rule: test_gymnasium_exact
            np.testing.assert_array_equal(ours.body_mass, ref.body_mass)
        np.testing.assert_array_equal(ours.geom_size, ref.geom_size)
        for name, body in bodies.items():
            assert body.robot == robot
            if name != "vanilla":  # another body, or the same one with another objective
                other_body = not np.array_equal(build_model(body).body_mass, ours.body_mass)
                assert other_body or body.run_direction != 1.0, (robot, name)


def test_bigleg_scales_only_the_shins_and_moves_nothing():
    vanilla, bigleg = build_model(shipped("vanilla")), build_model(shipped("bigleg"))
    gv, gb = geom_table(vanilla), geom_table(bigleg)
    for name in gv:
        size_v, pos_v = gv[name]
        size_b, pos_b = gb[name]
        np.testing.assert_array_equal(pos_b, pos_v, err_msg=name)
        expected = size_v * np.array([1.25, 1.25, 1]) if name in ("bshin", "fshin") else size_v
        np.testing.assert_allclose(size_b, expected, rtol=1e-12, err_msg=name)
    np.testing.assert_array_equal(bigleg.body_pos, vanilla.body_pos)


def test_total_mass_stays_14_and_shifts_to_the_shins():
    vanilla, bigleg = build_model(shipped("vanilla")), build_model(shipped("bigleg"))
    for model in (vanilla, bigleg):
        assert model.body_mass.sum() == pytest.approx(14.0, abs=1e-9)
    for body in ("bshin", "fshin"):
        assert bigleg.body(body).mass[0] > 1.5 * vanilla.body(body).mass[0]
    assert bigleg.body("torso").mass[0] < vanilla.body("torso").mass[0]


def test_move_children_keeps_limbs_attached(repo_root):
    longlegs = load_morphologies(repo_root / "config" / "morphologies.yaml")["halfcheetah"]["longlegs"]
    vanilla, model = build_model(shipped("vanilla")), build_model(longlegs)
    # the shin body hangs where the longer thigh now ends
    np.testing.assert_allclose(model.body("bshin").pos, vanilla.body("bshin").pos * 1.2)
    np.testing.assert_allclose(model.geom("bthigh").size[1], vanilla.geom("bthigh").size[1] * 1.2)
    np.testing.assert_array_equal(model.body("bthigh").pos, vanilla.body("bthigh").pos)


def test_the_shipped_morphology_file_loads_for_each_robot_it_names(repo_root):
    file = str(repo_root / "config" / "morphologies.yaml")
    found = resolve_morphologies(["vanilla", "bigfoot"], file)
    assert found["bigfoot"].geoms["bfoot"] == GeomScale(length=1.5, radius=1.25)
    build_model(found["bigfoot"])
    moon = resolve_morphologies(["vanilla", "moon"], file, robot="hopper")["moon"]
    np.testing.assert_allclose(build_model(moon).opt.gravity, [0, 0, -1.62])


def test_each_kind_of_edit_changes_the_compiled_model_as_asked_and_nothing_else():
    vanilla = build_model(shipped("vanilla", "hopper"))
    edited = build_model(
        Morphology(
            "edited",
            robot="hopper",
            geoms={"thigh_geom": GeomScale(length=1.5, radius=2.0)},
            masses={"foot": 3.0},
            joint_ranges={"leg_joint": (-90.0, 0.0)},  # the model file's unit: degrees
            gears={"foot_joint": 50.0},  # Hopper's actuators have no names: by their joint
            gravity=(0.0, 0.0, -5.0),
            friction=0.5,
        )
    )
    thigh, foot = vanilla.geom("thigh_geom").id, vanilla.body("foot").id
    np.testing.assert_allclose(edited.geom_size[thigh, :2], vanilla.geom_size[thigh, :2] * [2.0, 1.5])
    np.testing.assert_array_equal(edited.geom_pos, vanilla.geom_pos)  # grown about its centre
    assert edited.body_mass[vanilla.body("thigh").id] > 5 * vanilla.body_mass[vanilla.body("thigh").id]
    assert edited.body_mass[foot] == pytest.approx(3 * vanilla.body_mass[foot])
    np.testing.assert_allclose(edited.body_inertia[foot], 3 * vanilla.body_inertia[foot])
    np.testing.assert_allclose(edited.jnt_range[vanilla.joint("leg_joint").id], np.radians([-90.0, 0.0]))
    np.testing.assert_array_equal(edited.jnt_range[vanilla.joint("thigh_joint").id], vanilla.jnt_range[3])
    np.testing.assert_array_equal(edited.actuator_gear[:, 0], [200.0, 200.0, 50.0])
    np.testing.assert_array_equal(edited.opt.gravity, [0.0, 0.0, -5.0])
    np.testing.assert_allclose(edited.geom_friction[:, 0], vanilla.geom_friction[:, 0] * 0.5)
    np.testing.assert_array_equal(edited.geom_friction[:, 1:], vanilla.geom_friction[:, 1:])


@pytest.mark.parametrize(
    ("body", "refusal"),
    [
        (
            "geoms: {tail: {length: 2}}",
            r"task odd \(hopper\): no geom 'tail'; the robot's geoms: \[.*'thigh_geom'",
        ),
        ("masses: {wing: 2}", r"no body 'wing'; the robot's bodies: \['foot', 'leg', 'thigh', 'torso'\]"),
        ("joint_ranges: {knee: [0, 1]}", r"no joint 'knee'; the robot's joints: \[.*'leg_joint'"),
        ("gears: {motor9: 10}", r"no actuator 'motor9'; the robot's actuators: \['foot_joint', 'leg_joint'"),
        (
            "geoms: {thigh_geom: {length: 0}}",
            r"task odd \(hopper\): the scales of geom thigh_geom must be > 0",
        ),
        ("geoms: {thigh_geom: {lenght: 2}}", r"task 'odd' \(hopper\) is malformed: .*lenght"),
        ("masses: {foot: -1}", r"the mass factor of body foot must be > 0"),
        ("joint_ranges: {leg_joint: [5, 1]}", r"the range of joint leg_joint must have low < high"),
        ("gravity: [0, 0]", r"gravity must be three finite numbers"),
        ("friction: 0", r"friction must be > 0"),
        ("wings: 2", r"unknown keys \['wings'\]"),
        (
            "geoms: {thigh_geom: {length: 2}}\n      move_children: true",
            r"move_children needs geoms named after",
        ),
    ],
)
def test_a_bad_body_is_refused_at_load_naming_the_task_and_the_part(tmp_path, body, refusal):
    file = tmp_path / "bodies.yaml"
    file.write_text(f"bodies:\n  hopper:\n    odd:\n      {body}\n")
    with pytest.raises(ValueError, match=refusal) as refused:
        load_morphologies(file)
    assert str(file) in str(refused.value)


def test_unknown_names_robots_and_files_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match=r"unknown task/morphology \['bogus'\] of robot halfcheetah; known"):
        resolve_morphologies(["vanilla", "bogus"])
    # a run's tasks share one robot: another robot's body is not one of this robot's tasks
    with pytest.raises(ValueError, match=r"unknown task/morphology \['bigleg'\] of robot hopper"):
        resolve_morphologies(["vanilla", "bigleg"], robot="hopper")
    with pytest.raises(ValueError, match=r"unknown robot 'spider'; known: \['ant', 'halfcheetah'"):
        resolve_morphologies(["vanilla"], robot="spider")
    with pytest.raises(ValueError, match="not valid"):
        Morphology("Big Leg")
    with pytest.raises(ValueError, match="no geom 'tail'"):
        build_model(Morphology("odd", {"tail": GeomScale()}))
    for text, refusal in (
        ("morphologies:\n  x: {}\nbodies: {}\n", r"unknown top-level keys \['morphologies'\]"),
        ("morphologies: [1, 2]\n", "expected a mapping 'morphologies"),
        ("morphologies:\n  x: {segments: {tail: {length: 2}}}\n", "tail"),
        ("bodies:\n  spider:\n    x: {}\n", r"unknown robot 'spider'"),
        ("bodies: [1, 2]\n", "expected a mapping"),
        ("bodies: {hopper: {x: {geoms: }}", "cannot be read as YAML"),
    ):
        bad = tmp_path / "m.yaml"
        bad.write_text(text)
        with pytest.raises(ValueError, match=refusal):
            load_morphologies(bad)
    with pytest.raises(ValueError, match="cannot be read"):
        load_morphologies(tmp_path / "missing.yaml")


# config/morphologies.yaml before robots were data (commit 3d0a41f), as archived runs read it
CHEETAH_FORMAT = """
morphologies:
  longlegs:
    description: all leg segments 20% longer, limbs kept attached
    move_children: true
    segments:
      bthigh: {length: 1.2}
      bshin: {length: 1.2}
      bfoot: {length: 1.2}
      fthigh: {length: 1.2}
      fshin: {length: 1.2}
      ffoot: {length: 1.2}
  bigfoot:
    segments:
      bfoot: {length: 1.5, radius: 1.25}
      ffoot: {length: 1.5, radius: 1.25}
  backward:
    run_direction: -1.0
"""


def test_a_file_of_the_format_before_robots_reads_as_the_same_cheetah_bodies(tmp_path, repo_root):
    old = tmp_path / "morphologies.yaml"
    old.write_text(CHEETAH_FORMAT)
    bodies = load_morphologies(old)
    assert set(bodies) == {"halfcheetah"}
    today = load_morphologies(repo_root / "config" / "morphologies.yaml")["halfcheetah"]
    expected = {"longlegs": today["longlegs"], "bigfoot": today["bigfoot"], "backward": shipped("backward")}
    for name, body in bodies["halfcheetah"].items():
        undescribed = dataclasses.replace(expected[name], description="")
        assert dataclasses.replace(body, description="") == undescribed, name


def test_backward_is_the_vanilla_body_rewarded_for_running_the_other_way():
    from dpa_sim.robot_batch import RobotBatch

    backward = shipped("backward")
    np.testing.assert_array_equal(build_model(backward).geom_size, build_model(shipped("vanilla")).geom_size)
    actions = np.random.default_rng(1).uniform(-1, 1, size=(20, 3, 6))
    forward, back = RobotBatch(shipped("vanilla"), 3, seed=4), RobotBatch(backward, 3, seed=4)
    forward.reset(), back.reset()
    for a in actions:
        f, _ = forward.step(a)
        b, _ = back.step(a)
        np.testing.assert_array_equal(b.obs, f.obs)  # the same physics
        np.testing.assert_array_equal(b.reward_parts[:, 0], -f.reward_parts[:, 0])  # the run part flips
        np.testing.assert_array_equal(b.reward_parts[:, 1], f.reward_parts[:, 1])  # the control cost does not
    with pytest.raises(ValueError, match="run_direction"):
        Morphology("sideways", run_direction=0.5)
    assert math.isfinite(backward.run_direction)
