"""`dpa watch`: a policy from a run folder, a policy file or an anchor, as a video that an
independent decoder reads back, with the returns the evaluator scores; bad input refused."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import imageio_ffmpeg
import numpy as np
import pytest
import torch

from dpa_bringup.cli import main as dpa
from dpa_bringup.run_folder import config_doc
from dpa_evaluator.evaluation import run_episodes
from dpa_learner.anchor_store import AnchorStore
from dpa_learner.config import LearnerConfig
from dpa_learner.policy import ActorCritic
from dpa_learner.snapshot import PolicySnapshot
from dpa_msgs_py import contract
from dpa_msgs_py.policy_codec import policy_to_bytes
from dpa_msgs_py.records import PolicyWeights
from dpa_sim.config import SimConfig
from dpa_sim.morphology import resolve_morphologies
from dpa_sim.robot_batch import RobotBatch

EPISODE = 30  # env-steps: short videos


@pytest.fixture
def run(tmp_path):
    """A finished run's folder: its sim settings (short episodes) and its final policy."""
    folder = tmp_path / "run"
    folder.mkdir()
    sim = SimConfig(max_episode_steps=EPISODE)
    (folder / contract.CONFIG_FILE).write_text(json.dumps(config_doc(sim, LearnerConfig())))
    policy = ActorCritic(17, 6, seed=4)
    tensors = {k: v.detach().numpy() for k, v in policy.state_dict().items()}
    (folder / contract.POLICY_FILE).write_bytes(
        policy_to_bytes(PolicyWeights(0, 0, 0, "vanilla", 4, tensors))
    )
    AnchorStore(folder / "anchors").add(PolicySnapshot(policy), "vanilla", env_steps=0, score=1.0)
    return folder, PolicySnapshot(policy)


def decoded_frames(path) -> list[np.ndarray]:
    """The frames as ffmpeg decodes them (not the library that wrote them)."""
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    return [np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in reader]


def evaluated_return(policy: PolicySnapshot, task: str, seed: int) -> float:
    body = resolve_morphologies([task])[task]
    sim = RobotBatch(body, num_envs=1, seed=seed, max_episode_steps=EPISODE)
    return run_episodes(policy, sim, None, task)[0].episode_return


def test_a_run_folders_policy_becomes_a_video_of_every_step_with_the_evaluators_returns(
    run, tmp_path, capsys
):
    folder, policy = run
    out = tmp_path / "videos" / "bigleg.mp4"
    assert (
        dpa(["watch", str(folder), "--task", "bigleg", "--episodes", "2", "--seed", "5", "--out", str(out)])
        == 0
    )
    frames = decoded_frames(out)
    assert len(frames) == 2 * EPISODE and frames[0].shape == (240, 320, 3)
    assert frames[0].std() > 10 and not np.array_equal(frames[1], frames[EPISODE - 1])
    printed = capsys.readouterr().out
    for n, seed in enumerate((5, 6), 1):
        assert (
            f"bigleg episode {n} (seed {seed}): return {evaluated_return(policy, 'bigleg', seed):.1f}"
            in printed
        )


def test_an_anchor_and_a_policy_file_play_too_and_a_gif_holds_every_frame(run, tmp_path):
    folder, _ = run
    (anchor,) = (folder / "anchors").glob("*.pt")
    gif = tmp_path / "anchor.gif"
    assert dpa(["watch", str(folder / "anchors" / anchor.stem), "--task", "vanilla", "--out", str(gif)]) == 0
    assert len(decoded_frames(gif)) == EPISODE
    mp4 = tmp_path / "file.mp4"
    assert dpa(["watch", str(folder / contract.POLICY_FILE), "--task", "vanilla", "--out", str(mp4)]) == 0
    assert mp4.stat().st_size > 1000


@pytest.mark.parametrize(
    "change, says",
    [
        ({"source": "nowhere"}, "no such run folder"),
        ({"source": "corrupt"}, "not a policy file"),
        ({"task": "bigtail"}, "bigtail"),
        ({"out": "video.avi"}, "a video is .mp4 or .gif"),
        ({"out": "file/inside/a/file.mp4"}, "cannot write into"),
    ],
)
def test_a_bad_source_task_or_out_is_refused_with_one_line_and_nothing_is_written(
    run, tmp_path, capsys, change, says
):
    folder, _ = run
    (tmp_path / "corrupt").mkdir()
    (tmp_path / "corrupt" / contract.POLICY_FILE).write_bytes(b"\x00" * 100)
    (tmp_path / "file").write_text("a file, not a folder")
    source = {"nowhere": tmp_path / "nowhere", "corrupt": tmp_path / "corrupt"}.get(
        change.get("source"), folder
    )
    out = tmp_path / change.get("out", "video.mp4")
    before = sorted(tmp_path.rglob("*"))
    assert dpa(["watch", str(source), "--task", change.get("task", "vanilla"), "--out", str(out)]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("dpa watch: ") and says in line
    assert sorted(tmp_path.rglob("*")) == before


def test_a_checkpoint_without_a_policy_is_refused(tmp_path, capsys):
    path = tmp_path / "checkpoint.pt"
    torch.save({"counters": torch.zeros(3)}, path)
    assert dpa(["watch", str(path), "--task", "vanilla", "--out", str(tmp_path / "v.mp4")]) == 2
    assert "a checkpoint without a policy" in capsys.readouterr().err


def test_without_a_gl_backend_dpa_watch_stops_with_one_line_that_names_the_fix(run, tmp_path):
    folder, _ = run
    out = tmp_path / "v.mp4"
    code = "import sys; from dpa_bringup.cli import main; sys.exit(main(sys.argv[1:]))"
    args = [sys.executable, "-c", code, "watch", str(folder), "--task", "vanilla", "--out", str(out)]
    done = subprocess.run(args, capture_output=True, text=True, env={**os.environ, "MUJOCO_GL": "osmesa"})
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert "osmesa backend" in line and "cannot render" in line and "apt-get install libegl1" in line
    assert not out.exists()
