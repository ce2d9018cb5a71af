"""sim_node: N MuJoCo cheetahs behind the DPA topics and services.

    ros2 run dpa_sim sim_node --ros-args --params-file config/sim.yaml
    ros2 service call /dpa_sim/set_task/bigleg std_srvs/srv/Trigger
    ros2 topic echo /dpa/task

In lockstep (autostep_hz = 0) every action batch on /dpa/action that answers the current
step id steps all envs once, and the next batch goes out on /dpa/step. With autostep_hz > 0
the sim free-runs on a timer with its idle action and ignores /dpa/action.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import CompressedImage
from std_msgs.msg import String

from dpa_msgs_py import contract
from dpa_msgs_py.batch_codec import decode_action, encode_step
from dpa_msgs_py.event_codec import encode_events, episode_event
from dpa_msgs_py.params import declare_parameters
from dpa_msgs_py.records import Event, MalformedRecord
from dpa_runtime.lockstep import LockstepEndpoint
from dpa_runtime.node_main import run_node
from dpa_sim.camera import Camera
from dpa_sim.config import SimConfig
from dpa_sim.progress_file import restore_progress, write_progress
from dpa_sim.sim_session import SimOutput, SimSession, StaleAction

CAMERA_FRAME = "dpa_sim/env_0"  # the frame_id of the camera's images


class SimNode(Node):
    """Services, parameters, task/episode/diagnostics topics. The step/action traffic runs on
    `self.lockstep`, a lean node of its own (see dpa_runtime.lockstep); `_lock` guards the
    session between the two threads that spin them."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__(contract.SIM_NODE.name, **node_kwargs)
        self.session = SimSession(declare_parameters(self, SimConfig))
        cfg = self.session.config
        self._lock = threading.Lock()
        self.lockstep = LockstepEndpoint(
            f"{contract.SIM_NODE.name}_lockstep",
            contract.ACTION,
            contract.STEP,
            self._on_action,
            self.context,
        )
        self._pub_step = self.lockstep.publisher
        self._pub_task = self._publisher(contract.TASK)
        self._pub_episode = self._publisher(contract.EPISODE)
        self._pub_diag = self._publisher(contract.DIAGNOSTICS)
        if cfg.autostep_hz > 0:
            self.create_timer(1.0 / cfg.autostep_hz, self._on_autostep)
        for task in cfg.tasks:
            self._service(contract.set_task_service(task), self._set_task_handler(task))
        self._service(contract.SIM_RESET_SERVICE, self._on_reset)
        self.create_timer(cfg.diagnostics_period_s, self._publish_diagnostics)
        self.camera = None
        if cfg.camera_hz > 0:
            self._pub_camera = self._publisher(contract.CAMERA)
            warn = self.get_logger().warning
            size = (cfg.camera_width, cfg.camera_height)
            self.camera = Camera(*size, self._publish_frame, warn, model=self.session.core.model)
            self.create_timer(1.0 / cfg.camera_hz, self._on_camera)
        self._rate_mark = (time.monotonic(), self.session.env_steps)
        self._progress_file = Path(cfg.progress_file) if cfg.progress_file else None
        self._first = self._resumed() or self.session.current
        self._started = False  # whether a batch went out
        self._waited_since = time.monotonic()
        if cfg.wait_for_recorder_s > 0:  # the first batch once the recorder has matched
            self._recorder_timer = self.create_timer(0.05, self._publish_first_when_recorded)
        else:
            self._publish_first()
        mode = (
            f"free-running at {cfg.autostep_hz:g} Hz ({cfg.idle_action} actions)"
            if cfg.autostep_hz > 0
            else "lockstep"
        )
        schedule = ""
        if cfg.switch_every:
            schedule = f", switching every {cfg.switch_every} env-steps"
        elif cfg.blocks:
            schedule = f", blocks {', '.join(cfg.blocks)}, then again from the first"
        self.get_logger().info(
            f"{cfg.num_envs} envs on {self.session.task}, tasks {cfg.tasks}, {mode}, "
            f"seed {cfg.seed}{schedule}"
        )

    def _resumed(self) -> SimOutput | None:
        """A sim started again (after a crash) goes on from its progress file: the same
        env-steps, task and switch schedule, every env reset; from the file before it (one
        batch back) when the last cannot be used. StateFileError (the node stops, saying why
        in one line) when neither can."""
        if self._progress_file is None:
            return None
        restored = restore_progress(self._progress_file, self.session)
        if restored is None:
            return None
        if restored.newest_problem is not None:
            steps = self.session.config.num_envs
            back = f"env-step {self.session.env_steps}, one batch ({steps} env-steps) back"
            self.get_logger().warning(restored.fallback_line(back))
        self.get_logger().info(
            f"resumed from {restored.path}: env-step {self.session.env_steps} on "
            f"{self.session.task}, every env reset"
        )
        return restored.value

    def _publish_first(self) -> None:
        with self._lock:
            if not self._started:  # a service's batch may have gone out first: it is newer
                self._publish(self._first, task_changed=True)

    def _publish_first_when_recorded(self) -> None:
        """The first batch once /dpa/episode has a subscriber, or after wait_for_recorder_s
        without one (said in the log): what is published before the recorder has matched the
        sim's publishers never reaches the bag."""
        waited = time.monotonic() - self._waited_since
        recorded = self._pub_episode.get_subscription_count() > 0
        if not recorded and waited <= self.session.config.wait_for_recorder_s:
            return
        self.destroy_timer(self._recorder_timer)
        if not recorded:
            self.get_logger().warning(
                f"no recorder on {contract.EPISODE.name} after {waited:.0f} s: going on"
            )
        self._publish_first()

    def _publisher(self, topic: contract.Topic):
        return self.create_publisher(topic.msg_type, topic.name, topic.qos)

    def _service(self, name: str, callback) -> None:
        self.create_service(contract.service_type(), name, callback, qos_profile=contract.service_qos())

    # --- publishing -----------------------------------------------------------------------

    def _publish(self, out: SimOutput, task_changed: bool = False) -> None:
        self._started = True
        if self._progress_file is not None:
            # Before the batch goes out: a sim started again must not repeat a step id the
            # learner has seen (it would take the new batch for the latched old one).
            write_progress(self._progress_file, self.session.progress())
        if out.episodes:
            events = [episode_event(e) for e in out.episodes]
            self._pub_episode.publish(
                encode_events(events, contract.SIM_NODE.name, self.get_clock().now().to_msg())
            )
        if task_changed or out.task_changed:
            self._pub_task.publish(String(data=self.session.task))
        self._pub_step.publish(encode_step(out.batch))

    def _publish_diagnostics(self) -> None:
        with self._lock:
            self._publish_diagnostics_locked()

    def _publish_diagnostics_locked(self) -> None:
        now, steps = time.monotonic(), self.session.env_steps
        rate = (steps - self._rate_mark[1]) / max(now - self._rate_mark[0], 1e-9)
        self._rate_mark = (now, steps)
        c = self.session.counters
        values = {
            "task": self.session.task,
            "step_id": str(self.session.current.batch.step_id),
            "env_steps": str(steps),
            "env_steps_per_s": f"{rate:.1f}",
            "episodes": str(c.episodes),
            "task_switches": str(c.task_switches),
            "rejected_actions": str(c.rejected_actions),
            contract.MALFORMED_KEY: str(c.rejected_actions),  # every node's name for what it refused
            "stale_actions": str(c.stale_actions),
            "last_rejection": c.last_rejection,
            "camera_frames": str(self.camera.frames if self.camera is not None else 0),
        }
        message = f"{self.session.task}, {steps} env-steps, {c.rejected_actions} actions rejected"
        event = Event(name=contract.SIM_NODE.name, message=message, values=values)
        self._pub_diag.publish(
            encode_events([event], contract.SIM_NODE.name, self.get_clock().now().to_msg())
        )

    # --- callbacks ------------------------------------------------------------------------

    def _on_action(self, msg) -> None:
        session = self.session
        if session.config.autostep_hz > 0:
            return  # free-running: the timer steps with the idle action
        with self._lock:
            self._apply_action(msg)

    def _apply_action(self, msg) -> None:
        session = self.session
        try:
            action = decode_action(msg, session.config.num_envs, session.core.act_dim)
        except MalformedRecord as err:
            session.reject(str(err))
            self.get_logger().warning(
                f"rejected action batch: {err} ({session.counters.rejected_actions} rejected so far); "
                "physics not stepped",
                throttle_duration_sec=1.0,
            )
            return
        try:
            out = session.act(action)
        except StaleAction as err:  # normal right after a task switch or reset
            self.get_logger().debug(str(err))
            return
        self._publish(out)

    def _on_autostep(self) -> None:
        with self._lock:
            if self._started:  # after the first batch (which may wait for the recorder)
                self._publish(self.session.step(self.session.idle_actions()))

    def _on_camera(self) -> None:
        """Env 0's state to the camera thread, between two steps: the copy is all it costs here."""
        with self._lock:
            core = self.session.core
            self.camera.offer(core.model, core.data(0), self.get_clock().now().nanoseconds)

    def _publish_frame(self, jpeg: bytes, stamp_ns: int) -> None:
        """A camera frame (called from the camera's thread)."""
        msg = CompressedImage(format="jpeg")
        msg.header.stamp = Time(nanoseconds=stamp_ns).to_msg()
        msg.header.frame_id = CAMERA_FRAME
        msg.data = jpeg
        self._pub_camera.publish(msg)

    def _set_task_handler(self, task: str):
        def handle(request, response):
            with self._lock:
                out, response.message = self.session.set_task(task)
                if out is not None:
                    self._publish(out)
            response.success = True
            self.get_logger().info(response.message)
            return response

        return handle

    def _on_reset(self, request, response):
        with self._lock:
            out, response.message = self.session.reset()
            self._publish(out)
        response.success = True
        self.get_logger().info(response.message)
        return response

    def destroy_node(self) -> None:
        if self.camera is not None:
            self.camera.stop()
            self.get_logger().info(f"camera: {self.camera.frames} frames published")
        self.lockstep.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node("sim_node", SimNode, args)


if __name__ == "__main__":
    sys.exit(main())
