import numpy as np

from dpa_learner.detected_task import DetectedTask
from dpa_msgs_py.records import StepBatch, TaskChange


def change(method, to_task):
    return TaskChange(
        method, env_steps=100, step_id=7, from_task="task_0", to_task=to_task, score=9.0, threshold=5.0
    )


def test_follows_only_its_own_method_and_relabels_batches():
    detected = DetectedTask("dynamics")
    assert detected.task == "task_0"
    assert not detected.on_change(change("reward", "task_1"))
    assert detected.on_change(change("dynamics", "task_1"))
    assert not detected.on_change(change("dynamics", "task_1"))  # no move, no change
    batch = StepBatch(
        step_id=1,
        obs=np.zeros((2, 3)),
        final_obs=np.zeros((2, 3)),
        action=np.zeros((2, 1)),
        reward=np.zeros(2),
        reward_parts=np.zeros((2, 4)),
        terminated=np.zeros(2, bool),
        truncated=np.zeros(2, bool),
        flipped=np.zeros(2, bool),
        pitch=np.zeros(2),
        task="bigleg",
    )
    relabelled = detected.relabel(batch)
    assert relabelled.task == "task_1" and batch.task == "bigleg" and relabelled.obs is batch.obs
    assert detected.changes == 1
