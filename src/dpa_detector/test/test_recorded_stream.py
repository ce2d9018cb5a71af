"""recorded_stream: batches saved in chunks come back as they were; bad folders are named."""

import numpy as np
import pytest

from dpa_detector import recorded_stream
from dpa_detector.recorded_stream import StreamError, StreamWriter, detector_batch, read_stream
from dpa_msgs_py.records import StepBatch

TASKS = ["vanilla", "bigleg"]


def batch(i: int, rng: np.random.Generator) -> StepBatch:
    n = 3
    return detector_batch(
        step_id=i,
        obs=rng.normal(size=(n, 2)),
        final_obs=rng.normal(size=(n, 2)),
        action=rng.normal(size=(n, 1)).astype(np.float32),
        is_reset=i == 0,
        task=TASKS[i // 4 % 2],
        env_steps=i * n,
        obs_names=("x", "v"),
        action_names=("a",),
    )


def test_batches_come_back_in_order_across_chunks(tmp_path, monkeypatch):
    monkeypatch.setattr(recorded_stream, "CHUNK_BATCHES", 4)
    rng = np.random.default_rng(0)
    written = [batch(i, rng) for i in range(10)]
    writer = StreamWriter(tmp_path / "s", TASKS)
    for b in written:
        writer.add(b)
        b.obs[:] = 0.0  # the sim reuses its buffers: what was added must be a copy
    writer.close()
    assert len(list((tmp_path / "s").glob("chunk_*.npz"))) == 3  # 4 + 4 + the last 2
    rng = np.random.default_rng(0)
    for expected, got in zip([batch(i, rng) for i in range(10)], read_stream(tmp_path / "s"), strict=True):
        for field in ("step_id", "env_steps", "is_reset", "task", "obs_names", "action_names"):
            assert getattr(got, field) == getattr(expected, field)
        for field in ("obs", "final_obs", "action"):
            np.testing.assert_array_equal(getattr(got, field), getattr(expected, field))
    assert len(list(read_stream(tmp_path / "s", limit=1))) == 4


def test_an_existing_folder_is_not_written_into(tmp_path):
    (tmp_path / "s").mkdir()
    with pytest.raises(StreamError, match="exists"):
        StreamWriter(tmp_path / "s", TASKS)


def test_a_folder_without_names_or_with_a_corrupt_chunk_is_named(tmp_path):
    with pytest.raises(StreamError, match="not a recorded stream"):
        list(read_stream(tmp_path))
    writer = StreamWriter(tmp_path / "s", TASKS)
    writer.add(batch(0, np.random.default_rng(0)))
    writer.close()
    (tmp_path / "s" / "chunk_0000.npz").write_bytes(b"not a zip")
    with pytest.raises(StreamError, match="chunk_0000.npz"):
        list(read_stream(tmp_path / "s"))
