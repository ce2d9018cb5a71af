"""Frames of one env, offscreen: a camera that follows the robot's torso from its side.

MuJoCo picks its OpenGL backend from `MUJOCO_GL` when it is first imported; importing
`dpa_sim` sets it to `egl` on a machine without a display (Mesa renders in software there).
Without a working backend nothing but rendering is affected: `FrameRenderer` raises
RenderError, one line that names the fix.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

WIDTH, HEIGHT = 320, 240
CAMERA_DISTANCE = 3.5  # metres from the torso: Gymnasium's locomotion envs use 3 to 4
# Debian's packages for EGL with Mesa's software renderer (what a headless machine needs).
GL_PACKAGES = ("libegl1", "libegl-mesa0", "libgl1-mesa-dri")
FIX = (
    f"apt-get install {' '.join(GL_PACKAGES)}, and MUJOCO_GL=egl before mujoco is first imported "
    "(importing dpa_sim first sets it); on a desktop MUJOCO_GL=glfw"
)


# Mesa's software renderer spends 90 % of a frame on shadows and the floor's reflection: without
# them a frame costs a few ms of a core instead of ~90 ms, which the sim's camera needs.
_COSTLY = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION)


class RenderError(RuntimeError):
    """No frame can be rendered here; the message says why and what to install."""


class FrameRenderer:
    """RGB frames (height x width x 3, uint8) of a model's states. Its GL context belongs to
    the thread that made it: make and use one in the same thread."""

    def __init__(
        self, model: mujoco.MjModel, width: int = WIDTH, height: int = HEIGHT, smooth: bool = True
    ) -> None:
        """`smooth`: edges anti-aliased (4 samples a pixel), for videos; without, a frame costs
        about a third (the live camera)."""
        if width < 1 or height < 1:
            raise ValueError(f"a frame needs a width and height >= 1, got {width} x {height}")
        # The offscreen buffer must hold the frame (MuJoCo's default is 640 x 480).
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        samples = model.vis.quality.offsamples  # read when the renderer's buffers are made
        model.vis.quality.offsamples = samples if smooth else 0
        try:
            self._renderer = mujoco.Renderer(model, height, width)
        except Exception as err:  # ImportError, RuntimeError, mujoco.FatalError: no GL here
            raise RenderError(
                f"{_backend()} cannot render ({type(err).__name__}: {_first_line(err)}); fix: {FIX}"
            ) from None
        finally:
            model.vis.quality.offsamples = samples
        self.model = model
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.camera.trackbodyid = 1  # the root body: the torso of every Gymnasium robot
        self.camera.distance = CAMERA_DISTANCE
        self.camera.azimuth, self.camera.elevation = 90.0, -10.0  # from the side, a little above
        self.camera.lookat[:] = 0.0

    def render(self, data: mujoco.MjData) -> np.ndarray:
        self._renderer.update_scene(data, self.camera)
        for flag in _COSTLY:
            self._renderer.scene.flags[flag] = False
        return self._renderer.render()

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> FrameRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _backend() -> str:
    """The OpenGL backend MuJoCo took when it was first imported, as MUJOCO_GL names it."""
    module = getattr(getattr(mujoco, "GLContext", None), "__module__", "")
    asked = os.environ.get("MUJOCO_GL") or "glfw"
    if module.endswith("gl_context"):  # MuJoCo's stand-in: the backend did not load
        return f"MuJoCo's {asked} backend (it did not load)"
    taken = module.rsplit(".", 1)[-1] or "no"
    if taken != asked:  # MUJOCO_GL set after mujoco's first import: too late to count
        return f"MuJoCo's {taken} backend (MUJOCO_GL={asked} came after mujoco was imported)"
    return f"MuJoCo's {taken} backend"


def _first_line(err: Exception) -> str:
    return (str(err).splitlines() or [""])[0]


def open_viewer(model: mujoco.MjModel, data: mujoco.MjData):
    """MuJoCo's interactive viewer on a display, following `data` at each `sync()`."""
    if not os.environ.get("DISPLAY"):
        raise RenderError("render_mode='human' needs a display (DISPLAY is not set); use 'rgb_array'")
    import mujoco.viewer

    try:
        return mujoco.viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False)
    except Exception as err:  # no GLFW window here
        raise RenderError(f"cannot open MuJoCo's viewer ({type(err).__name__}: {err})") from None
