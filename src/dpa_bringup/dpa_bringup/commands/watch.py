"""`dpa watch SOURCE --task TASK --out FILE`: a policy's episodes on a body, as a video."""

from __future__ import annotations

import argparse
from pathlib import Path

from dpa_bringup.commands import Subparsers, error


def _watch(args: argparse.Namespace) -> int:
    """0: written; 2: a bad SOURCE, task, --out or --episodes, or no renderer (nothing written)."""
    import dataclasses

    from dpa_evaluator.episode_video import record_episode
    from dpa_evaluator.policy_source import PolicySourceError, load_policy
    from dpa_sim.morphology import resolve_morphologies
    from dpa_sim.rendering import RenderError
    from dpa_sim.video import VideoError, check_video_path, write_video

    out = Path(args.out)
    if args.episodes < 1:
        return error("watch", "--episodes must be >= 1")
    try:
        check_video_path(out)
        source = load_policy(args.source)
        body = resolve_morphologies([args.task], source.sim.morphology_file, source.sim.robot)[args.task]
        # Scored as the evaluator scores: the run's reward shaping, episodes never cut at a flip.
        flip = dataclasses.replace(source.sim.flip, terminate_on_flip=False)
        frames, fps = [], 20.0
        for n in range(args.episodes):
            seed = args.seed + n
            shown = record_episode(
                source.policy, body, seed, flip, source.sim.max_episode_steps, args.stochastic
            )
            frames += shown.frames
            fps = shown.fps
            e = shown.episode
            flipped = f", flipped {e.flip_steps} steps" if e.flipped else ""
            returned = f"return {e.episode_return:.1f}{flipped}"
            print(f"dpa watch: {args.task} episode {n + 1} (seed {seed}): {returned}")
        write_video(frames, out, fps)
    except (PolicySourceError, VideoError, RenderError, ValueError) as err:
        return error("watch", err)
    print(f"dpa watch: {out} ({len(frames)} frames at {fps:g} frames/s)")
    return 0


def register(sub: Subparsers) -> None:
    p = sub.add_parser(
        "watch",
        help="a policy's episodes on a body as a video (.mp4 or .gif), and their returns",
        description="SOURCE is a run folder (its final policy), a policy file (.safetensors), a learner "
        "checkpoint (checkpoint.pt, run_checkpoint.pt) or RUN/anchors/<id>. Each frame shows the task, "
        "the step, the return so far, and a red border while the robot is flipped.",
    )
    p.add_argument("source", metavar="SOURCE")
    p.add_argument("--task", required=True, help="the body to run it on (vanilla, bigleg, or the run's own)")
    p.add_argument("--out", required=True, metavar="FILE", help="the video: .mp4 (H.264) or .gif")
    p.add_argument("--episodes", type=int, default=1, help="episodes, one after another in the video")
    p.add_argument("--stochastic", action="store_true", help="sampled actions (default: the mean action)")
    p.add_argument("--seed", type=int, default=0, help="the first episode's reset (then seed + 1, ...)")
    p.set_defaults(func=_watch)
