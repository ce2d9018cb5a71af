"""A policy evaluated, logged and filmed: what evaluator_node and `dpa train` both do with each
policy the learner publishes, so the two leave the same files.

Videos (`video_every`): one deterministic episode per task, the very episode of the
evaluation's first env (its seed), at the first evaluation, then every `video_every`
env-steps, and at the run's last; an MP4 per task (`<task>-<env_steps>.mp4`) and a GIF of it
in TensorBoard. They are made before the scores go out, so a run that ends when its last
evaluation is back has its last videos too. A machine that cannot render says so once and
evaluates on without them.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from dpa_evaluator.config import EvaluatorConfig
from dpa_evaluator.episode_video import record_episode
from dpa_evaluator.evaluation import episode_seed, evaluate_policy, snapshot_of
from dpa_evaluator.evaluation_log import EvaluationLog
from dpa_msgs_py.records import EvalResult, PolicyWeights
from dpa_sim.morphology import resolve_morphologies
from dpa_sim.rendering import RenderError
from dpa_sim.video import gif_bytes, write_video

TENSORBOARD_EVERY = 4  # TensorBoard's GIF: every 4th frame at half the size (a few MB, not tens)


class PolicyEvaluator:
    def __init__(
        self,
        config: EvaluatorConfig,
        out: Path | None,
        warn: Callable[[str], None] = print,
        purge_step: int | None = None,
    ) -> None:
        """`out`: where eval.jsonl, TensorBoard and (unless config.video_dir says otherwise)
        the videos go; None: nowhere (scores only). `purge_step`: see EvaluationLog."""
        self.config, self.warn = config, warn
        self.log = EvaluationLog(out, purge_step) if out is not None else None
        video_dir = config.video_dir or (out / "videos" if out is not None else "")
        self.video_dir = Path(video_dir) if video_dir else None
        self.video_every = config.video_every if self.video_dir is not None else 0
        if config.video_every and self.video_dir is None:
            warn("no videos: neither out_dir nor video_dir says where they go")
        self._last_video: int | None = None  # env-steps of the last policy filmed

    def evaluate(self, weights: PolicyWeights) -> list[EvalResult]:
        """Every task's scores (ValueError for tensors that are no actor-critic's), the videos
        when due, and both logged."""
        results = evaluate_policy(weights, self.config)
        if self.videos_due(weights):
            self._last_video = weights.env_steps
            try:
                self.film(weights)
            except RenderError as err:
                self.warn(f"no videos: {err}")
                self.video_every = 0
        if self.log is not None:
            self.log.write(results)
        return results

    def videos_due(self, weights: PolicyWeights) -> bool:
        """At the first evaluation, each time training passes another multiple of video_every,
        and at the run's last."""
        every = self.video_every
        if not every:
            return False
        first = self._last_video is None
        return first or weights.final or weights.env_steps // every > self._last_video // every

    def film(self, weights: PolicyWeights) -> list[Path]:
        """One deterministic episode per task as `<task>-<env_steps>.mp4` (and in TensorBoard)."""
        policy, config = snapshot_of(weights), self.config
        written = []
        for task, body in resolve_morphologies(config.tasks, config.morphology_file, config.robot).items():
            seed = episode_seed(weights.seed, weights.eval_index, task)
            shown = record_episode(policy, body, seed, config.flip, config.max_episode_steps)
            path = self.video_dir / f"{task}-{weights.env_steps}.mp4"
            written.append(write_video(shown.frames, path, shown.fps))
            if self.log is not None:
                small = [f[::2, ::2] for f in shown.frames[::TENSORBOARD_EVERY]]
                gif = gif_bytes([np.ascontiguousarray(f) for f in small], shown.fps / TENSORBOARD_EVERY)
                self.log.video(f"video/{task}", gif, small[0].shape, weights.env_steps)
        return written

    def close(self) -> None:
        if self.log is not None:
            self.log.close()
