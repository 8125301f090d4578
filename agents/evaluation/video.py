"""Videos of evaluation episodes (GIF with one shared palette, or MP4 through imageio)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gpocc_env.render.animation import write_gif


def write_video(
    frames: Sequence[np.ndarray], path: str | Path, fps: int = 10
) -> Path:  # frames: [H, W, 3] uint8
    """Write ``frames`` to ``path`` (``.gif``: one shared palette, :func:`gpocc_env.render.animation.
    write_gif`; ``.mp4``: imageio, needs imageio-ffmpeg)."""
    if not frames:
        raise ValueError(f"write_video: no frames for {path}")
    path = Path(path)
    stack = [np.asarray(f, dtype=np.uint8) for f in frames]
    if path.suffix == ".gif":
        return write_gif(stack, path, fps=fps)
    import imageio.v2 as imageio

    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(path, stack, fps=fps)
    return path
