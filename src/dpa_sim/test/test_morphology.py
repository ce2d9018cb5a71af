import numpy as np
import pytest

from dpa_sim.morphology import (
    PRESETS,
    Morphology,
    SegmentScale,
    build_model,
    load_morphologies,
    resolve_morphologies,
)


def geom_table(model):
    return {
        model.geom(i).name: (model.geom_size[i].copy(), model.geom_pos[i].copy()) for i in range(model.ngeom)
    }


def test_bigleg_scales_only_the_shins_and_moves_nothing():
    vanilla, bigleg = build_model(PRESETS["vanilla"]), build_model(PRESETS["bigleg"])
    gv, gb = geom_table(vanilla), geom_table(bigleg)
    for name in gv:
        size_v, pos_v = gv[name]
        size_b, pos_b = gb[name]
        np.testing.assert_array_equal(pos_b, pos_v, err_msg=name)
        expected = size_v * np.array([1.25, 1.25, 1]) if name in ("bshin", "fshin") else size_v
        np.testing.assert_allclose(size_b, expected, rtol=1e-12, err_msg=name)
    np.testing.assert_array_equal(bigleg.body_pos, vanilla.body_pos)


def test_total_mass_stays_14_and_shifts_to_the_shins():
    vanilla, bigleg = build_model(PRESETS["vanilla"]), build_model(PRESETS["bigleg"])
    for model in (vanilla, bigleg):
        assert model.body_mass.sum() == pytest.approx(14.0, abs=1e-9)
    for body in ("bshin", "fshin"):
        assert bigleg.body(body).mass[0] > 1.5 * vanilla.body(body).mass[0]
    assert bigleg.body("torso").mass[0] < vanilla.body("torso").mass[0]


def test_move_children_keeps_limbs_attached(repo_root):
    longlegs = load_morphologies(repo_root / "config" / "morphologies.yaml")["longlegs"]
    vanilla, model = build_model(PRESETS["vanilla"]), build_model(longlegs)
    # the shin body hangs where the longer thigh now ends
    np.testing.assert_allclose(model.body("bshin").pos, vanilla.body("bshin").pos * 1.2)
    np.testing.assert_allclose(model.geom("bthigh").size[1], vanilla.geom("bthigh").size[1] * 1.2)
    np.testing.assert_array_equal(model.body("bthigh").pos, vanilla.body("bthigh").pos)


def test_shipped_morphology_file_loads(repo_root):
    found = resolve_morphologies(["vanilla", "bigfoot"], str(repo_root / "config" / "morphologies.yaml"))
    assert found["bigfoot"].segments["bfoot"] == SegmentScale(length=1.5, radius=1.25)
    build_model(found["bigfoot"])


def test_unknown_names_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown task/morphology.*'bogus'.*known"):
        resolve_morphologies(["vanilla", "bogus"])
    with pytest.raises(ValueError, match="unknown segments"):
        Morphology("odd", {"tail": SegmentScale()})
    with pytest.raises(ValueError, match="must be > 0"):
        Morphology("odd", {"bshin": SegmentScale(length=0)})
    with pytest.raises(ValueError, match="not valid"):
        Morphology("Big Leg")
    bad = tmp_path / "m.yaml"
    bad.write_text("morphologies:\n  x:\n    segments:\n      bshin: {lenght: 2}\n")
    with pytest.raises(ValueError, match="malformed"):
        load_morphologies(bad)


def test_backward_is_the_vanilla_body_rewarded_for_running_the_other_way(repo_root):
    from dpa_sim.cheetah_batch import CheetahBatch

    backward = load_morphologies(repo_root / "config" / "morphologies.yaml")["backward"]
    np.testing.assert_array_equal(build_model(backward).geom_size, build_model(PRESETS["vanilla"]).geom_size)
    actions = np.random.default_rng(1).uniform(-1, 1, size=(20, 3, 6))
    forward, back = CheetahBatch(PRESETS["vanilla"], 3, seed=4), CheetahBatch(backward, 3, seed=4)
    forward.reset(), back.reset()
    for a in actions:
        f, _ = forward.step(a)
        b, _ = back.step(a)
        np.testing.assert_array_equal(b.obs, f.obs)  # the same physics
        np.testing.assert_array_equal(b.reward_parts[:, 0], -f.reward_parts[:, 0])  # the run part flips
        np.testing.assert_array_equal(b.reward_parts[:, 1], f.reward_parts[:, 1])  # the control cost does not
    with pytest.raises(ValueError, match="run_direction"):
        Morphology("sideways", run_direction=0.5)
