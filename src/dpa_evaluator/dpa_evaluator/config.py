"""The evaluator's typed configuration (the `dpa_evaluator` section of a parameter file)."""

from __future__ import annotations

from dataclasses import dataclass

from dpa_msgs_py.params import option
from dpa_runtime import float_kernels
from dpa_sim.config import FlipOptions


@dataclass
class EvaluatorConfig:
    eval_episodes: int = option(8, "episodes per task and policy (run side by side, one env each)")
    stochastic: bool = option(False, "also evaluate the sampled policy (the deterministic one always)")
    robot: str = option("halfcheetah", "the robot, as the sim's")
    tasks: list[str] = option(["vanilla", "bigleg"], "every task of the experiment: each body is evaluated")
    morphology_file: str = option("", "YAML file with more bodies, as the sim's")
    max_episode_steps: int = option(1000, "episode length, as the sim's")
    flip: FlipOptions = option(
        FlipOptions(), "the sim's reward shaping against flips (dpa up and dpa train: never termination)"
    )
    out_dir: str = option("", "eval.jsonl and TensorBoard scalars go to OUT_DIR ('' = none)")
    video_every: int = option(
        0,
        "a video of one deterministic episode per task at the first evaluation, every this many env-steps "
        "of training and at the last (0: none), to VIDEO_DIR/<task>-<env_steps>.mp4 and TensorBoard",
    )
    video_dir: str = option("", "where the videos go ('' = OUT_DIR/videos)")
    torch_threads: int = option(1, "torch intra-op threads")
    float_kernels: str = option(float_kernels.FROM_ENVIRONMENT, float_kernels.NODE_HELP)
    nice: int = option(
        10, "CPU priority below training's (os.nice): it evaluates in what training leaves idle; 0: equal"
    )

    def validate(self) -> None:
        from dpa_sim.morphology import resolve_morphologies

        if self.eval_episodes < 1:
            raise ValueError(f"eval_episodes must be >= 1, got {self.eval_episodes}")
        if not self.tasks:
            raise ValueError("tasks must name at least one task")
        if self.max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1, got {self.max_episode_steps}")
        if not 0 <= self.nice <= 19:
            raise ValueError(f"nice must be in [0, 19], got {self.nice}")
        if self.torch_threads < 1:
            raise ValueError(f"torch_threads must be >= 1, got {self.torch_threads}")
        if self.video_every < 0:
            raise ValueError(f"video_every must be >= 0, got {self.video_every}")
        float_kernels.check_node_mode(self.float_kernels)
        self.flip.validate()
        resolve_morphologies(self.tasks, self.morphology_file, self.robot)  # an unknown task is refused here
