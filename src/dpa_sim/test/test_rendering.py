"""Frames from the real offscreen renderer: not blank, a body's shins and a flip show, and a
machine without the backend gets one line that names the fix."""

from __future__ import annotations

import os
import subprocess
import sys

import gymnasium
import mujoco
import numpy as np
import pytest

import dpa_sim  # noqa: F401, I001 (first: it chooses MuJoCo's GL backend, then registers the envs)
from dpa_sim.morphology import build_model, resolve_morphologies
from dpa_sim.rendering import HEIGHT, WIDTH, FrameRenderer


def frame(task: str, pitch: float = 0.0) -> np.ndarray:
    """One frame of `task`'s body at its initial pose, turned by `pitch` radians."""
    model = build_model(resolve_morphologies([task])[task])
    data = mujoco.MjData(model)
    data.qpos[2] = pitch  # rooty: the torso's rotation about the y axis
    mujoco.mj_forward(model, data)
    with FrameRenderer(model) as renderer:
        return renderer.render(data)


def test_a_frame_is_the_configured_size_and_not_blank():
    image = frame("vanilla")
    assert image.shape == (HEIGHT, WIDTH, 3) and image.dtype == np.uint8
    assert image.std() > 10  # floor, sky and the cheetah, not one colour


def test_the_bodies_differ_in_their_shins_and_a_flipped_cheetah_differs_from_an_upright_one():
    vanilla, bigleg = frame("vanilla"), frame("bigleg")
    changed = np.abs(vanilla.astype(int) - bigleg.astype(int)).max(axis=2) > 30
    assert changed.mean() > 0.002, "the longer shins should change some pixels"
    flipped = frame("vanilla", pitch=np.pi)
    assert (np.abs(vanilla.astype(int) - flipped.astype(int)).max(axis=2) > 30).mean() > 0.002
    assert np.array_equal(frame("vanilla"), vanilla)  # the same state, the same frame


def test_the_gymnasium_env_renders_rgb_array_at_the_fps_of_its_dt():
    env = gymnasium.make("DPA/HalfCheetahBigLeg-v0", render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    first = env.render()
    for _ in range(10):
        env.step(env.action_space.sample())
    assert first.shape == (120, 160, 3) and not np.array_equal(first, env.render())
    assert env.metadata["render_fps"] == round(1 / env.unwrapped.dt)
    env.close()
    with pytest.raises(ValueError, match="render_mode must be one of"):
        gymnasium.make("DPA/HalfCheetahVanilla-v0", render_mode="ascii")


def test_without_a_gl_backend_a_renderer_fails_with_one_line_and_the_sim_still_steps():
    code = (
        "import dpa_sim, gymnasium\n"
        "from dpa_sim.rendering import FrameRenderer, RenderError\n"
        "env = gymnasium.make('DPA/HalfCheetahVanilla-v0')\n"
        "env.reset(seed=0); env.step(env.action_space.sample())\n"
        "try:\n"
        "    FrameRenderer(env.unwrapped.model)\n"
        "except RenderError as err:\n"
        "    print(err)\n"
    )
    # libosmesa is not what this project installs: a backend named but missing
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**os.environ, "MUJOCO_GL": "osmesa"},
    )
    assert done.returncode == 0, done.stderr
    (line,) = done.stdout.splitlines()
    assert line.startswith("MuJoCo's osmesa backend") and "cannot render" in line
    assert "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri" in line


def test_human_mode_without_a_display_says_so_in_one_line(monkeypatch):
    from dpa_sim.rendering import RenderError

    monkeypatch.delenv("DISPLAY", raising=False)
    env = gymnasium.make("DPA/HalfCheetahVanilla-v0", render_mode="human")
    env.reset(seed=0)
    with pytest.raises(RenderError, match="needs a display"):
        env.render()
    env.close()
