"""GIFs with one shared palette: frames, timing and colours survive the write."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from gpocc_env.render.animation import write_gif


def _frames(n: int = 12) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    colours = rng.integers(0, 256, size=(6, 3), dtype=np.uint8)  # flat class colours, as the map is
    frames = []
    for i in range(n):
        f = np.zeros((24, 40, 3), dtype=np.uint8)
        f[:, :20] = colours[i % 6]
        f[:, 20:] = colours[(i + 3) % 6]
        f[:4, :4] = (10 * i, 255 - 10 * i, 128)  # a moving part
        frames.append(f)
    return frames


def test_write_gif_keeps_every_frame_its_colours_and_the_frame_rate(tmp_path):
    frames = _frames()
    path = write_gif(frames, tmp_path / "out" / "episode.gif", fps=5)
    im = Image.open(path)
    assert im.n_frames == len(frames) and im.info["loop"] == 0
    for i, f in enumerate(frames):
        im.seek(i)
        assert im.info["duration"] == 200  # 5 fps
        back = np.asarray(im.convert("RGB"), dtype=np.int16)
        assert back.shape == f.shape
        # a palette of 255 colours from a sample holds these few colours nearly exactly
        assert np.abs(back - f).max() <= 8
    assert not list((tmp_path / "out").glob(".*tmp*"))  # no temporary file left behind


@pytest.mark.parametrize(
    ("frames", "fps", "match"),
    [
        ([], 10, "no frames"),
        ([np.zeros((4, 4, 3), np.uint8), np.zeros((4, 5, 3), np.uint8)], 10, "one size"),
        ([np.zeros((4, 4), np.uint8)], 10, r"\[H, W, 3\]"),
        ([np.zeros((4, 4, 3), np.uint8)], 0, "fps"),
    ],
)
def test_write_gif_refuses_what_it_cannot_write(tmp_path, frames, fps, match):
    with pytest.raises(ValueError, match=match):
        write_gif(frames, tmp_path / "x.gif", fps=fps)
    assert not (tmp_path / "x.gif").exists()
