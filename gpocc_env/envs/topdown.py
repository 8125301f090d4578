"""Top-down projections of 3D class grids: obstacle / explored rasters and a semantic map for drawing."""

from __future__ import annotations

import numpy as np

from gpocc_env.core.classes import CLASS_COLORS, ClassId
from gpocc_env.core.grid import VoxelGridSpec


def z_band_slice(grid: VoxelGridSpec, z_lo: float, z_hi: float) -> slice:
    """Voxel layers of the world-aligned ``grid`` whose centres lie in ``[z_lo, z_hi]`` (world heights)."""
    k_lo = int(np.ceil((z_lo - grid.origin[2]) / grid.voxel_size - 0.5))
    k_hi = int(np.floor((z_hi - grid.origin[2]) / grid.voxel_size - 0.5)) + 1
    return slice(max(k_lo, 0), max(min(k_hi, grid.shape[2]), 0))


def obstacle_and_explored(
    labels: np.ndarray,  # [X, Y, Z] uint8 class ids, scene grid
    observed: np.ndarray,  # [X, Y, Z] bool, scene grid
    band: slice,
) -> tuple[np.ndarray, np.ndarray]:
    """``(occupied [X, Y] bool, explored_free [X, Y] bool)``.

    A column is occupied when a voxel in the agent's height ``band`` has a class; explored-free when
    any of its voxels was observed and it is not occupied.
    """
    occupied = np.any(labels[:, :, band] > 0, axis=2)
    explored = np.any(observed, axis=2) & ~occupied
    return occupied, explored


def semantic_topdown(
    labels: np.ndarray,  # [X, Y, Z] uint8 class ids
    observed: np.ndarray | None = None,  # [X, Y, Z] bool, None = all known
) -> np.ndarray:
    """``[X, Y]`` uint8: class of the highest non-ceiling occupied voxel of each column (0 where none).

    Columns with nothing observed get 255 (unknown) when ``observed`` is given.
    """
    solid = (labels > 0) & (labels != ClassId.CEILING)
    nz = labels.shape[2]
    top = nz - 1 - np.argmax(solid[:, :, ::-1], axis=2)  # [X, Y] highest solid layer
    out = np.take_along_axis(labels, top[:, :, None], axis=2)[:, :, 0]
    out = np.where(np.any(solid, axis=2), out, 0).astype(np.uint8)
    if observed is not None:
        out[~np.any(observed, axis=2)] = 255
    return out


def colorize_topdown(top: np.ndarray, unknown_rgb: tuple[int, int, int] = (40, 40, 40)) -> np.ndarray:
    """``[X, Y]`` class ids -> ``[Y, X, 3]`` uint8 image, north (+y) up, east (+x) right."""
    img = np.empty((*top.shape, 3), dtype=np.uint8)
    known = top < len(CLASS_COLORS)
    img[known] = CLASS_COLORS[top[known]]
    img[~known] = unknown_rgb
    return np.ascontiguousarray(np.transpose(img, (1, 0, 2))[::-1])
