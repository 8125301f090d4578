"""Pictures of the driving env: the BEV semantic map of an ego-grid labelling and the composite frame."""

from __future__ import annotations

import numpy as np

from gpocc_env.core.classes import colorize_outdoor
from gpocc_env.mappers.protocol import Frame


def bev_from_labels(labels: np.ndarray) -> np.ndarray:  # labels: [X, Y, Z] uint8
    """``[X, Y]`` uint8: the class of the highest occupied voxel of each column, 0 where the column is empty."""
    occupied = labels > 0
    top = labels.shape[2] - 1 - np.argmax(occupied[:, :, ::-1], axis=2)
    out = np.take_along_axis(labels, top[..., None], axis=2)[..., 0]
    return np.where(occupied.any(axis=2), out, 0).astype(np.uint8)


def bev_image(bev: np.ndarray, side: int) -> np.ndarray:  # bev: [X, Y] class ids of the ego grid
    """``[side, side, 3]`` uint8 colours of an ego-grid BEV map, forward up and the ego's left on the left."""
    img = colorize_outdoor(bev[::-1, ::-1])
    rows = (np.arange(side) * img.shape[0] // side)[:, None]
    cols = (np.arange(side) * img.shape[1] // side)[None]
    return img[rows, cols]


# Rig indices (front, front-left, front-right, back, back-left, back-right) in the nuScenes devkit's
# 2 x 3 layout: front-left, front, front-right over back-left, back, back-right.
_LAYOUT: tuple[tuple[int, int, int], ...] = ((1, 0, 2), (4, 3, 5))


def composite(frames: list[Frame], maps: list[np.ndarray]) -> np.ndarray:  # maps: each [X, Y] class ids
    """The six views in two rows (front-left, front, front-right / back-left, back, back-right), then the maps."""
    rows = [np.concatenate([frames[i].rgb for i in row], axis=1) for row in _LAYOUT]
    views = np.concatenate(rows, axis=0)  # [2H, 3W, 3]
    return np.concatenate([views, *(bev_image(m, views.shape[0]) for m in maps)], axis=1)
