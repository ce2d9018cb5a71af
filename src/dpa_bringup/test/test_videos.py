"""Videos during training: the evaluator films one deterministic episode per task at the first
evaluation, every `video_every` env-steps and at the last, as MP4s and in TensorBoard, without
changing a number."""

from __future__ import annotations

import imageio_ffmpeg
import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from dpa_bringup.run_plan import RunOverrides, load_plan
from dpa_bringup.train import train_in_process
from dpa_msgs_py import contract
from dpa_msgs_py.record_log import read_evaluations

EPISODE = 40
SHORT = {
    contract.SIM_NODE.name: {"num_envs": 4, "max_episode_steps": EPISODE},
    contract.LEARNER_NODE.name: {"total_env_steps": 1024, "eval_every": 256, "ppo": {"num_steps": 32}},
}


def plan(video_every: int):
    setting = SHORT | {contract.EVALUATOR_NODE.name: {"video_every": video_every, "eval_episodes": 2}}
    return load_plan(None, RunOverrides(seed=1, switch_every=512, setting=setting))


def frames_of(path) -> int:
    reader = imageio_ffmpeg.read_frames(str(path))
    next(reader)
    return sum(1 for _ in reader)


@pytest.mark.slow  # two short trainings
def test_videos_at_the_first_evaluation_every_video_every_env_steps_and_the_last_change_no_number(
    repo_root, tmp_path
):
    assert train_in_process(plan(640), tmp_path / "filmed", progress=False) == 0
    assert train_in_process(plan(0), tmp_path / "plain", progress=False) == 0
    evaluated = [e.env_steps for e in read_evaluations(tmp_path / "filmed" / contract.EVAL_FILE)]
    assert sorted(set(evaluated)) == [256, 512, 768, 1024]
    videos = tmp_path / "filmed" / "videos"
    names = sorted(p.name for p in videos.iterdir())
    assert names == sorted(
        f"{task}-{steps}.mp4" for task in ("vanilla", "bigleg") for steps in (256, 768, 1024)
    )
    assert all(frames_of(videos / name) == EPISODE for name in names)
    assert not (tmp_path / "plain" / "videos").exists()
    assert read_evaluations(tmp_path / "filmed" / contract.EVAL_FILE) == read_evaluations(
        tmp_path / "plain" / contract.EVAL_FILE
    )
    events = EventAccumulator(
        str(tmp_path / "filmed" / contract.TENSORBOARD_DIR / "evaluator"), {"images": 0}
    )
    events.Reload()
    assert sorted(events.Tags()["images"]) == ["video/bigleg", "video/vanilla"]
    gifs = events.Images("video/bigleg")
    assert [g.step for g in gifs] == [
        256,
        768,
        1024,
    ]  # the first, past 640, the last and gifs[0].encoded_image_string[:6] == b"GIF89a"
