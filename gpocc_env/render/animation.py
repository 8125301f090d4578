"""Animated GIFs of episodes: one palette for the whole animation, written atomically.

A GIF holds at most 256 colours per frame. Quantising every frame on its own (imageio's pillow
plugin) costs ~28 ms per 256 x 768 frame on this project's CPU, most of a 150-step demo's writing
time. The env's pictures are mostly flat class colours next to a small camera image, so one
palette, computed once from a sample of frames and shared by all of them (no dithering), keeps them
as they look and takes about a third of the time; a shared palette also keeps a colour from
flickering between frames.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gpocc_env.core.files import atomic_path

_PALETTE_SAMPLES = 8  # frames the palette is computed from, evenly spread over the animation


def shared_palette(frames: Sequence[np.ndarray], colors: int = 255):  # frames: [H, W, 3] uint8
    """A PIL palette image of at most ``colors`` colours (median cut) from a sample of ``frames``."""
    from PIL import Image

    if not 2 <= colors <= 256:
        raise ValueError(f"shared_palette: colors must be in [2, 256], got {colors}")
    step = max(1, len(frames) // _PALETTE_SAMPLES)
    sample = np.concatenate([np.asarray(f, dtype=np.uint8) for f in frames[::step]], axis=0)
    return Image.fromarray(sample).quantize(colors=colors, method=Image.Quantize.MEDIANCUT)


def write_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float = 10.0) -> Path:
    """Write ``frames`` (each ``[H, W, 3]`` uint8, all the same size) as a looping GIF at ``fps``.

    Raises:
        ValueError: No frames, frames of different sizes or not RGB uint8, or ``fps`` not positive.
    """
    from PIL import Image

    path = Path(path)
    if not frames:
        raise ValueError(f"write_gif: no frames for {path}")
    if not fps > 0:
        raise ValueError(f"write_gif: fps must be > 0, got {fps}")
    shapes = {np.shape(f) for f in frames}
    if len(shapes) != 1 or len(next(iter(shapes))) != 3 or next(iter(shapes))[2] != 3:
        raise ValueError(f"write_gif: frames must be [H, W, 3] and of one size, got shapes {sorted(shapes)}")
    palette = shared_palette(frames)
    images = [
        Image.fromarray(np.asarray(f, dtype=np.uint8)).quantize(palette=palette, dither=Image.Dither.NONE)
        for f in frames
    ]
    # GIF delays are in hundredths of a second; PIL takes milliseconds and rounds to them
    with atomic_path(path) as tmp:
        images[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=max(10, round(1000.0 / fps)),
            loop=0,
        )
    return path
