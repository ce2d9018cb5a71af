"""Where a run's evaluations are written: OUT/eval.jsonl and OUT/tensorboard/evaluator.

evaluator_node and `dpa train`'s in-process evaluation both write through it, so the two
leave the same files.
"""

from __future__ import annotations

from pathlib import Path

from dpa_learner.tensorboard_log import TensorBoardLog
from dpa_msgs_py import contract
from dpa_msgs_py.record_log import MetricsLog
from dpa_msgs_py.records import EvalResult


class EvaluationLog:
    def __init__(self, out: str | Path, purge_step: int | None = None) -> None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        self._jsonl = MetricsLog(out / contract.EVAL_FILE)
        self._tensorboard = TensorBoardLog(out / contract.TENSORBOARD_DIR / "evaluator", purge_step)

    def write(self, results: list[EvalResult]) -> None:
        for result in results:
            self._jsonl.write(result)
        self._tensorboard.evaluation(results)

    def video(self, tag: str, gif: bytes, shape: tuple[int, ...], env_steps: int) -> None:
        self._tensorboard.image(tag, gif, shape, env_steps)

    def close(self) -> None:
        self._jsonl.close()
        self._tensorboard.close()
