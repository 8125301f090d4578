"""Size limits checked before the env allocates anything whose size comes from its input.

A scene's extent and the configured cell sizes set the size of every grid and raster the env
builds; one stray vertex (or a file in millimetres read as metres) turns a 10 m room into a 20 km
one, and a typo in a cell size asks for tens of GiB. Each limit below is far above what an indoor
scene needs, and each check names the likely cause instead of failing inside numpy or GL.

| limit | value | what it bounds |
| --- | --- | --- |
| :data:`MAX_SCENE_EXTENT_M` | 100 m | any side of a scene's bounding box (an indoor scene: tens of metres) |
| :data:`MAX_OUTDOOR_SCENE_EXTENT_M` | 1000 m | the same for a scene of outdoor classes (the street scenes: a few hundred metres) |
| :data:`MAX_GRID_VOXELS` | 2**28 | the scene voxel grid (256 MiB of uint8 labels) |
| :data:`MAX_RASTER_CELLS` | 2**26 | a 2D floor raster: coverage, collisions (64 MiB per bool raster) |
| :data:`MAX_TRIANGLE_EDGE_VOXELS` | 16384 | one triangle's longest edge when it is voxelized |
| :data:`MAX_IMAGE_SIDE` | 4096 px | a camera image side (GL framebuffers; 128 MiB of RGB-D per 4096^2 frame) |
"""

from __future__ import annotations

import math
from collections.abc import Sequence

MAX_SCENE_EXTENT_M: float = 100.0
MAX_OUTDOOR_SCENE_EXTENT_M: float = 1000.0
MAX_GRID_VOXELS: int = 1 << 28
MAX_RASTER_CELLS: int = 1 << 26
MAX_TRIANGLE_EDGE_VOXELS: int = 1 << 14
MAX_IMAGE_SIDE: int = 4096

_AXES = "xyz"


def check_extent(
    lo: Sequence[float], hi: Sequence[float], what: str, limit_m: float = MAX_SCENE_EXTENT_M
) -> None:
    """Raise ValueError unless the box ``lo .. hi`` is finite and no side exceeds ``limit_m`` (:data:`MAX_SCENE_EXTENT_M`)."""
    if not all(math.isfinite(float(v)) for v in (*lo, *hi)):
        raise ValueError(f"{what}: bounds {list(lo)} .. {list(hi)} hold NaN or inf")
    sides = [float(h) - float(l) for l, h in zip(lo, hi, strict=True)]
    axis = max(range(len(sides)), key=lambda i: sides[i])
    if sides[axis] > limit_m:
        raise ValueError(
            f"{what}: scene extent {sides[axis]:.0f} m along {_AXES[axis]} ({float(lo[axis]):.6g} .. "
            f"{float(hi[axis]):.6g}) exceeds the limit of {limit_m:.0f} m: a stray vertex? "
            "check units (a file in millimetres or centimetres needs unit_scale)"
        )


def check_grid_voxels(shape: Sequence[int], voxel_size: float, what: str) -> None:
    """Raise ValueError if a grid of ``shape`` has more than :data:`MAX_GRID_VOXELS` voxels."""
    n = math.prod(int(s) for s in shape)
    if n > MAX_GRID_VOXELS:
        extent = [round(int(s) * voxel_size, 2) for s in shape]
        raise ValueError(
            f"{what}: {' x '.join(str(int(s)) for s in shape)} = {n:,} voxels ({n / 2**30:.1f} GiB of labels) "
            f"exceeds the limit of {MAX_GRID_VOXELS:,}: voxel_size {voxel_size} m is too small for a "
            f"{extent} m scene, or a stray vertex makes the scene that large"
        )


def check_raster_cells(shape: Sequence[int], cell_m: float, what: str, setting: str) -> None:
    """Raise ValueError if a 2D raster of ``shape`` has more than :data:`MAX_RASTER_CELLS` cells.

    Args:
        shape: The raster's cell counts.
        cell_m: Its cell, metres.
        what: What the raster is, for the message.
        setting: The config field that sets ``cell_m``, for the message.
    """
    n = math.prod(int(s) for s in shape)
    if n > MAX_RASTER_CELLS:
        extent = [round(int(s) * cell_m, 2) for s in shape]
        raise ValueError(
            f"{what}: {' x '.join(str(int(s)) for s in shape)} = {n:,} cells exceeds the limit of "
            f"{MAX_RASTER_CELLS:,}: {setting}={cell_m} m is too small for a {extent} m scene"
        )
