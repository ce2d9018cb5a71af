"""Flip detection: an env whose robot lies on its back or head, or fell, confirmed over k steps.

Per env and step the criterion is: the torso's angle from upright past `flip_angle`
(|pitch| > angle; pi/2 means upside down), or the sim's `flipped` flag, when `use_contact`
(the robot's own fall: HalfCheetah's head or torso on the floor, Hopper's and Walker2d's
unhealthy state, Ant's torso upside down; dpa_sim.robots). A FLIP event is reported when the
criterion has held `confirm_steps` steps in a row: a single head tap while running is not a
flip, and on its back a cheetah keeps its pitch near pi even while its contacts flicker. A
step whose episode the fall ended (terminated: Hopper and Walker2d when unhealthy, any robot
with terminate_on_flip) confirms it at once: no step follows to count. Once flipped, a RECOVERY event is
reported when the criterion has been false `recover_steps` steps in a row; its `steps` is
how long the env was flipped, from the first step of the run that confirmed the flip to
the last step the criterion held.

Episode ends: an env whose episode ends (done) restarts from an upright reset, so its
state is cleared after that step is judged. A flip that is still on then ends *quietly*,
with no RECOVERY: a recovery means the cheetah got up by itself, which a reset is not
(the episode's end is on /dpa/episode for whoever needs it). A reset batch, or a gap in
step ids (consecutive steps can no longer be counted), clears every env the same way.
"""

from __future__ import annotations

import numpy as np

from dpa_detector.config import FlipDetectorConfig
from dpa_msgs_py.records import FLIP, RECOVERY, FlipEvent, StepBatch


class FlipDetector:
    def __init__(self, config: FlipDetectorConfig | None = None) -> None:
        self.config = config or FlipDetectorConfig()
        self.config.validate()
        self._last_step_id: int | None = None
        self._clear(0)

    def _clear(self, num_envs: int) -> None:
        self.flipped = np.zeros(num_envs, dtype=bool)  # confirmed flipped, per env
        self._run = np.zeros(num_envs, dtype=np.int64)  # steps in a row the criterion held
        self._off = np.zeros(num_envs, dtype=np.int64)  # steps in a row it did not, while flipped
        self._start = np.zeros(num_envs, dtype=np.int64)  # step id the flip began
        self._last_held = np.zeros(num_envs, dtype=np.int64)  # step id the criterion last held

    def criterion(self, batch: StepBatch) -> np.ndarray:
        crit = np.abs(batch.pitch) > self.config.flip_angle
        return crit | batch.flipped if self.config.use_contact else crit

    def observe(self, batch: StepBatch) -> list[FlipEvent]:
        follows = self._last_step_id is not None and batch.step_id == self._last_step_id + 1
        self._last_step_id = batch.step_id
        if batch.is_reset or not follows or len(self.flipped) != batch.num_envs:
            self._clear(batch.num_envs)
            if batch.is_reset:
                return []
        cfg, step = self.config, batch.step_id
        crit = self.criterion(batch)
        was_flipped = self.flipped.copy()
        self._run = np.where(crit, self._run + 1, 0)
        self._off = np.where(crit, 0, self._off + 1)
        self._last_held = np.where(crit, step, self._last_held)

        events = []
        confirmed = (self._run >= cfg.confirm_steps) | (crit & batch.terminated)
        for i in np.flatnonzero(~was_flipped & confirmed):
            self.flipped[i] = True
            self._start[i] = step - self._run[i] + 1
            events.append(self._event(FLIP, i, batch, int(self._run[i])))
        for i in np.flatnonzero(was_flipped & (self._off >= cfg.recover_steps)):
            self.flipped[i] = False
            events.append(self._event(RECOVERY, i, batch, int(self._last_held[i] - self._start[i] + 1)))

        # A finished episode restarts upright: whatever was going on ends without a report.
        done = batch.done
        self.flipped[done] = False
        self._run[done] = self._off[done] = 0
        return events

    def _event(self, kind: str, i: int, batch: StepBatch, steps: int) -> FlipEvent:
        return FlipEvent(
            kind, int(i), batch.env_steps, batch.step_id, float(batch.pitch[i]), steps, batch.task
        )
