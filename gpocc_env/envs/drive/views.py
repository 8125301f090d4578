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


def composite(frames: list[Frame], maps: list[np.ndarray]) -> np.ndarray:  # maps: each [X, Y] class ids
    """The six views in two rows (front, front-left, front-right / back, back-left, back-right), then the maps."""
    rows = [np.concatenate([f.rgb for f in frames[i : i + 3]], axis=1) for i in (0, 3)]
    views = np.concatenate(rows, axis=0)  # [2H, 3W, 3]
    return np.concatenate([views, *(bev_image(m, views.shape[0]) for m in maps)], axis=1)
