"""Videos of evaluation episodes (GIF or MP4 through imageio)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np


def write_video(
    frames: Sequence[np.ndarray], path: str | Path, fps: int = 10
) -> Path:  # frames: [H, W, 3] uint8
    """Write ``frames`` to ``path`` (``.gif``: imageio's pillow plugin; ``.mp4``: needs imageio-ffmpeg)."""
    import imageio.v2 as imageio

    if not frames:
        raise ValueError(f"write_video: no frames for {path}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stack = [np.asarray(f, dtype=np.uint8) for f in frames]
    if path.suffix == ".gif":
        imageio.mimsave(path, stack, duration=1.0 / fps, loop=0)
    else:
        imageio.mimsave(path, stack, fps=fps)
    return path
