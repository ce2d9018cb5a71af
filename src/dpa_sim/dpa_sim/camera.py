"""The sim's camera: env 0's state, rendered and JPEG-encoded in a thread of its own.

The lockstep thread only copies env 0's state (`offer`, microseconds); the camera thread
renders it into a private MjData of the same model, so the physics never waits for a frame
(MuJoCo's renderer releases the GIL). A state offered while the last one is being rendered
replaces any waiting one: the camera drops frames, never the sim's pace.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from dpa_sim.rendering import FrameRenderer, RenderError
from dpa_sim.video import jpeg_bytes

CAMERA_NICE = 10  # how far below the sim's own priority the camera thread runs


@dataclass
class CameraState:
    model: mujoco.MjModel  # the body at the time: a task switch brings another model
    qpos: np.ndarray
    qvel: np.ndarray
    stamp_ns: int  # when the state was taken (the frame's header stamp)


class Camera:
    """Renders the states it is offered, the latest first, and hands each JPEG to `sink`;
    `on_error` hears once why it cannot render (then it renders nothing more)."""

    def __init__(
        self,
        width: int,
        height: int,
        sink: Callable[[bytes, int], None],
        on_error: Callable[[str], None],
        model: mujoco.MjModel | None = None,
    ) -> None:
        """`model`: the body to get ready for at once (its GL context and first frame cost
        more than a hundred frames after), before the sim steps."""
        self.size, self.sink, self.on_error = (width, height), sink, on_error
        self._model = model
        self.frames = 0  # JPEGs handed to the sink
        self._waiting: CameraState | None = None
        self._wake = threading.Condition()
        self._stopped = False
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
        self._thread.start()

    def offer(self, model: mujoco.MjModel, data: mujoco.MjData, stamp_ns: int) -> None:
        state = CameraState(model, data.qpos.copy(), data.qvel.copy(), stamp_ns)
        with self._wake:
            self._waiting = state
            self._wake.notify()

    def _next(self) -> CameraState | None:
        with self._wake:
            while self._waiting is None and not self._stopped:
                self._wake.wait()
            state, self._waiting = self._waiting, None
            return None if self._stopped else state

    def _run(self) -> None:
        # Below the physics: on a busy machine the camera takes what the stepping leaves (Linux
        # gives a thread, and the renderer's threads it starts, a priority of its own).
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), min(19, os.nice(0) + CAMERA_NICE))
        renderer, data = None, None
        try:
            if self._model is not None:  # ready before the first state comes
                renderer, data = self._renderer_for(self._model)
                renderer.render(data)
            while (state := self._next()) is not None:
                if renderer is None or renderer.model is not state.model:
                    if renderer is not None:
                        renderer.close()
                    renderer, data = self._renderer_for(state.model)
                data.qpos[:], data.qvel[:] = state.qpos, state.qvel
                mujoco.mj_forward(state.model, data)
                self.sink(jpeg_bytes(renderer.render(data)), state.stamp_ns)
                self.frames += 1
        except RenderError as err:
            self.on_error(f"camera off: {err}")
        finally:
            if renderer is not None:
                renderer.close()

    def _renderer_for(self, model: mujoco.MjModel) -> tuple[FrameRenderer, mujoco.MjData]:
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        return FrameRenderer(model, *self.size, smooth=False), data

    def stop(self) -> None:
        with self._wake:
            self._stopped = True
            self._wake.notify()
        self._thread.join(timeout=5.0)
