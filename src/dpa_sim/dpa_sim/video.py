"""Frames to files: an overlay of what is happening, MP4 through imageio-ffmpeg (which ships
its own ffmpeg), GIF and JPEG through Pillow."""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

FORMATS = (".mp4", ".gif")
FLIPPED_MARK = (220, 40, 40)  # the frame's border while the robot is flipped


class VideoError(ValueError):
    """A video that cannot be written; the message names the file and why."""


def overlay(frame: np.ndarray, lines: Sequence[str], flipped: bool = False) -> np.ndarray:
    """`frame` with `lines` of text in its top left corner, and a red border while `flipped`."""
    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    y = 4
    for line in lines:
        left, top, right, bottom = draw.textbbox((6, y), line)
        draw.rectangle((left - 2, top - 1, right + 2, bottom + 1), fill=(0, 0, 0))
        draw.text((6, y), line, fill=(255, 255, 255))
        y = bottom + 3
    if flipped:
        width, height = image.size
        draw.rectangle((0, 0, width - 1, height - 1), outline=FLIPPED_MARK, width=4)
        draw.text((width - 60, 6), "FLIPPED", fill=FLIPPED_MARK)
    return np.asarray(image)


def check_video_path(path: Path) -> None:
    """VideoError unless `path` ends in .mp4 or .gif and its folder can be written (made if
    missing): asked before any episode runs, so a bad --out costs nothing and writes nothing."""
    if path.suffix.lower() not in FORMATS:
        raise VideoError(f"{path}: a video is {' or '.join(FORMATS)}")
    folder = path.parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir() or not _writable(folder):
        raise VideoError(f"{path}: cannot write into {folder}")


def _writable(folder: Path) -> bool:
    return os.access(folder, os.W_OK | os.X_OK)


def write_video(frames: Sequence[np.ndarray], path: Path, fps: float) -> Path:
    """The frames as an MP4 (H.264) or a GIF, by `path`'s suffix; written whole or not at all."""
    check_video_path(path)
    if not frames:
        raise VideoError(f"{path}: no frames to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.part{path.suffix}")
    try:
        if path.suffix.lower() == ".gif":
            partial.write_bytes(gif_bytes(frames, fps))
        else:
            _write_mp4(frames, partial, fps)
        partial.replace(path)
    finally:
        partial.unlink(missing_ok=True)
    return path


def _write_mp4(frames: Sequence[np.ndarray], path: Path, fps: float) -> None:
    import imageio.v2 as imageio

    # yuv420p for every player; a size that is a multiple of 16 needs no padding
    with imageio.get_writer(
        path, format="FFMPEG", fps=fps, codec="libx264", pixelformat="yuv420p", macro_block_size=16
    ) as writer:
        for frame in frames:
            writer.append_data(frame)


def gif_bytes(frames: Sequence[np.ndarray], fps: float) -> bytes:
    """An animated GIF of the frames (what TensorBoard's image tab plays)."""
    images = [Image.fromarray(f) for f in frames]
    out = io.BytesIO()
    images[0].save(
        out, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0
    )
    return out.getvalue()


def jpeg_bytes(frame: np.ndarray, quality: int = 80) -> bytes:
    out = io.BytesIO()
    Image.fromarray(frame).save(out, format="JPEG", quality=quality)
    return out.getvalue()
