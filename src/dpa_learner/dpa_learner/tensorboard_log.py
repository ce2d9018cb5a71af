"""TensorBoard scalars of a run (`tensorboard --logdir runs`): PPO updates and evaluations.

The learner writes `train/...` per update and the evaluator `eval/<task>/...` per evaluated
task, both over training env-steps, each into a folder of its own under OUT/tensorboard.
"""

from __future__ import annotations

from pathlib import Path

from dpa_msgs_py.records import EvalResult, UpdateStats

UPDATE_SCALARS = (
    "episode_return_mean",
    "good_return_mean",
    "policy_loss",
    "value_loss",
    "entropy",
    "kl_anchor",
    "kl_anchor_before",
    "kl_anchor_after",
    "kl_hidden",
    "approx_kl",
    "clip_fraction",
    "explained_variance",
    "learning_rate",
    "anchor_lambda",
    "flip_rate",
    "env_steps_per_s",
)
EVAL_SCALARS = (
    "return_mean",
    "return_std",
    "return_min",
    "return_max",
    "unshaped_return_mean",
    "flipped_share",
)


class TensorBoardLog:
    def __init__(self, folder: str | Path, purge_step: int | None = None) -> None:
        """`purge_step`: a resumed run's env-step; what was logged from there on is dropped."""
        from torch.utils.tensorboard import SummaryWriter  # tensorboard only when a run writes here

        # its own thread writes the file
        self.writer = SummaryWriter(str(folder), flush_secs=10, purge_step=purge_step)

    def update(self, stats: UpdateStats) -> None:
        for name in UPDATE_SCALARS:
            if (value := getattr(stats, name)) is not None:
                self.writer.add_scalar(f"train/{name}", value, stats.env_steps)

    def evaluation(self, results: list[EvalResult]) -> None:
        for r in results:
            mode = "deterministic" if r.deterministic else "stochastic"
            for name in EVAL_SCALARS:
                self.writer.add_scalar(f"eval/{r.task}/{mode}/{name}", getattr(r, name), r.env_steps)

    def image(self, tag: str, encoded: bytes, shape: tuple[int, ...], step: int) -> None:
        """An encoded image (PNG, JPEG or an animated GIF, which TensorBoard plays) as it is."""
        from tensorboard.compat.proto.summary_pb2 import Summary

        height, width = shape[:2]
        # add_image would re-encode a still frame: an animation goes in as it is, by the file writer
        image = Summary.Image(height=height, width=width, colorspace=3, encoded_image_string=encoded)
        self.writer._get_file_writer().add_summary(Summary(value=[Summary.Value(tag=tag, image=image)]), step)

    def close(self) -> None:
        self.writer.close()
