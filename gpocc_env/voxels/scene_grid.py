"""Ground-truth semantic occupancy of a whole scene on its world-aligned grid (docs/architecture.md §3 "Voxel size" / "Scene grid").

Shell parts (walls, floor, ceiling, windows) are voxelized as surfaces, solid parts (furniture,
objects) filled; where parts overlap, :mod:`gpocc_env.voxels.priority` decides. The grid covers
the scene bounds plus one voxel of padding on every side, at 0.08 m by default.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gpocc_env.core.classes import CLASS_NAMES, IGNORE, NUM_CLASSES
from gpocc_env.core.grid import VOXEL_SIZE, VoxelGridSpec
from gpocc_env.scenes.scene import SemanticScene
from gpocc_env.voxels import cache as _cache
from gpocc_env.voxels.priority import resolve_claims
from gpocc_env.voxels.rasterize import filled_voxels, surface_voxels

logger = logging.getLogger(__name__)

GRID_PAD_VOXELS = 1


@dataclass(frozen=True, eq=False)  # arrays: identity equality and hash
class SceneOccupancy:
    """A scene's semantic occupancy.

    Attributes:
        grid: World-aligned grid (rotation identity).
        labels: ``[X, Y, Z]`` uint8 class ids, 0 empty, 255 unknown; read-only (it may be shared
            through the cache: copy it to edit).
    """

    grid: VoxelGridSpec
    labels: np.ndarray

    def __post_init__(self) -> None:
        if self.labels.shape != self.grid.shape:
            raise ValueError(
                f"SceneOccupancy: labels shape {self.labels.shape} != grid shape {self.grid.shape}"
            )
        if self.labels.dtype != np.uint8:
            raise ValueError(f"SceneOccupancy: labels must be uint8, got {self.labels.dtype}")

    def class_counts(self) -> np.ndarray:
        """``[256]`` int64 voxel count per label value."""
        return np.bincount(self.labels.reshape(-1), minlength=256)

    def class_volumes(self) -> dict[str, float]:
        """Occupied volume per class name, m^3 (``"unknown"`` for 255); empty is left out."""
        counts = self.class_counts()
        vol = self.grid.voxel_size**3
        out = {CLASS_NAMES[c]: float(counts[c] * vol) for c in range(1, NUM_CLASSES)}
        out["unknown"] = float(counts[IGNORE] * vol)
        return out


def scene_grid_spec(scene: SemanticScene, voxel_size: float = VOXEL_SIZE) -> VoxelGridSpec:
    """The world-aligned grid over ``scene``'s bounds, padded by :data:`GRID_PAD_VOXELS`."""
    return VoxelGridSpec.around_bounds(scene.bounds, voxel_size=voxel_size, pad=GRID_PAD_VOXELS)


def _voxelize(scene: SemanticScene, grid: VoxelGridSpec) -> np.ndarray:
    claims = []
    for part in scene.parts:
        if part.kind == "solid":
            idx = filled_voxels(part.mesh, grid, name=part.name)
        else:
            idx = surface_voxels(part.mesh.vertices, part.mesh.faces, grid)
        claims.append((part.class_id, idx))
    return resolve_claims(grid.num_voxels, claims).reshape(grid.shape)


def voxelize_scene(
    scene: SemanticScene,
    voxel_size: float = VOXEL_SIZE,
    cache: bool = True,
    disk_cache: bool = True,
    cache_dir: Path | None = None,
) -> SceneOccupancy:
    """Voxelize ``scene`` (shells as surfaces, solids filled, overlaps by the priority rule).

    Args:
        scene: The scene.
        voxel_size: Voxel edge, metres.
        cache: Use the caches at all (in-memory LRU keyed by a hash of the geometry).
        disk_cache: Also read / write the on-disk cache (with ``cache``).
        cache_dir: Disk cache root; default :func:`gpocc_env.voxels.cache.default_cache_dir`
            (``$GPOCC_CACHE`` or ``~/.cache/gpocc_env``).

    Returns:
        The scene's :class:`SceneOccupancy` (labels read-only).
    """
    if not voxel_size > 0:
        raise ValueError(f"voxelize_scene: voxel_size must be positive, got {voxel_size}")
    key = _cache.scene_key(scene, voxel_size) if cache else ""
    if cache:
        hit = _cache.memory_get(key)
        root = Path(cache_dir) if cache_dir is not None else _cache.default_cache_dir()
        if hit is None and disk_cache:
            hit = _cache.disk_get(root, key)
            if hit is not None:
                hit[1].setflags(write=False)
                _cache.memory_put(key, *hit)
        if hit is not None:
            return SceneOccupancy(grid=hit[0], labels=hit[1])
    grid = scene_grid_spec(scene, voxel_size)
    labels = _voxelize(scene, grid)
    labels.setflags(write=False)
    logger.info(
        "voxelized %r: grid %s, %d occupied voxels", scene.name, grid.shape, int(np.count_nonzero(labels))
    )
    if cache:
        _cache.memory_put(key, grid, labels)
        if disk_cache:
            _cache.disk_put(root, key, grid, labels)
    return SceneOccupancy(grid=grid, labels=labels)
