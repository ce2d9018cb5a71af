"""The sim's typed configuration (the `dpa_sim` section of `config/sim.yaml`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from dpa_msgs_py.params import check_period, option
from dpa_msgs_py.task_schedule import TaskSchedule


@dataclass
class FlipOptions:
    """The seed paper's flip counter-measures, all off by default.

    Each adds its own reward part (see records.REWARD_PARTS), so Gymnasium's unshaped reward
    (run + ctrl) is always recoverable.
    """

    head_contact_penalty: float = option(0.0, "reward subtracted on every step the head touches the floor")
    terminate_on_flip: bool = option(
        False, "end the episode (terminated) when the robot falls (HalfCheetah: head or torso on the floor)"
    )
    head_height_bonus: float = option(0.0, "reward added per step: this factor x head height (m)")

    def validate(self) -> None:
        # an infinite reward part makes every batch one with Inf: refused by its readers
        if not (math.isfinite(self.head_contact_penalty) and math.isfinite(self.head_height_bonus)):
            raise ValueError("head_contact_penalty and head_height_bonus must be finite numbers")


@dataclass
class SimConfig:
    robot: str = option(
        "halfcheetah",
        "the robot every task is a body of: halfcheetah, hopper, walker2d or ant (dpa_sim.robots)",
    )
    num_envs: int = option(16, "number of robots stepped together in one batch")
    tasks: list[str] = option(
        ["vanilla", "bigleg"], "task (= body) names of the robot; one set_task service each"
    )
    initial_task: str = option("vanilla", "task the sim starts on")
    morphology_file: str = option(
        "", "YAML file with more bodies (shipped: dpa_sim/bodies.yaml, e.g. vanilla and bigleg)"
    )
    seed: int = option(0, "env i is seeded with seed + i, as Gymnasium's vector envs do")
    switch_every: int = option(0, "switch to the next task every K env-steps (0: only on a service call)")
    blocks: list[str] = option(
        [],
        "instead of switch_every: the task blocks as 'TASK:ENV_STEPS' items, run in order and then "
        "again from the first; initial_task must be the first block's task",
    )
    max_episode_steps: int = option(1000, "episode time limit (truncation), as in HalfCheetah-v5")
    physics_threads: int = option(
        1,
        "threads stepping the envs' physics, the calling one among them (MuJoCo releases the "
        "GIL); 2 puts both cores to work while the learner waits; the results are the same",
    )
    autostep_hz: float = option(
        0.0, "0: wait for the learner's actions; > 0: free-run at this many batches/s"
    )
    idle_action: str = option("zero", "action when free-running: 'zero' or 'random' (seeded)")
    camera_hz: float = option(
        0.0, "frames/s of env 0 on /dpa/camera/image/compressed (JPEG), rendered beside the stepping (0: off)"
    )
    camera_width: int = option(320, "camera frame width in pixels")
    camera_height: int = option(240, "camera frame height in pixels")
    diagnostics_period_s: float = option(1.0, "period of the /diagnostics status (s)")
    wait_for_recorder_s: float = option(
        0.0,
        "hold the first step batch until a recorder listens on /dpa/episode, at most this long (s; "
        "0: no wait): dpa up sets it when it records, so a short run's episodes reach the bag",
    )
    flip: FlipOptions = option(FlipOptions(), "flip counter-measures")
    progress_file: str = option(
        "",
        "a file the sim keeps its place in after every batch (env-steps, task, block, next switch; "
        "written atomically): a sim started with it goes on from there ('' = none)",
    )

    def validate(self) -> None:
        if self.num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {self.num_envs}")
        if not self.tasks:
            raise ValueError("tasks must name at least one task")
        self.schedule()  # initial_task, switch_every and blocks
        if self.physics_threads < 1:
            raise ValueError(f"physics_threads must be >= 1, got {self.physics_threads}")
        if self.switch_every < 0 or self.max_episode_steps < 0 or self.autostep_hz < 0:
            raise ValueError("switch_every, max_episode_steps and autostep_hz must be >= 0")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        check_period("diagnostics_period_s", self.diagnostics_period_s)
        for rate in ("autostep_hz", "camera_hz"):  # 0: off; otherwise a timer's 1 / rate
            if getattr(self, rate) != 0:
                check_period(f"1 / {rate}", 1.0 / getattr(self, rate))
        if not math.isfinite(self.wait_for_recorder_s):
            raise ValueError(f"wait_for_recorder_s must be finite, got {self.wait_for_recorder_s}")
        self.flip.validate()
        if self.wait_for_recorder_s < 0:
            raise ValueError(f"wait_for_recorder_s must be >= 0, got {self.wait_for_recorder_s}")
        if self.camera_hz < 0 or self.camera_width < 1 or self.camera_height < 1:
            raise ValueError(
                f"camera_hz must be >= 0 and the camera's size >= 1, got {self.camera_hz} and "
                f"{self.camera_width} x {self.camera_height}"
            )
        from dpa_sim.robots import robot_named

        robot_named(self.robot)
        if self.idle_action not in ("zero", "random"):
            raise ValueError(f"idle_action must be 'zero' or 'random', got {self.idle_action!r}")

    def schedule(self) -> TaskSchedule:
        """The task blocks that switch_every or blocks give (ValueError when they are bad)."""
        return TaskSchedule.of(self.tasks, self.initial_task, self.switch_every, self.blocks)
