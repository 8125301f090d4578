"""Ground-truth semantic occupancy of a street scene: the static scene grid and the ego-centred grid.

- Scene grid: world-aligned, 0.5 m voxels (the paper's nuScenes resolution, SurroundOcc), faces at
  z = -0.25 + 0.5 k, so that the ground slabs (z -0.2 .. +0.15) are the one layer around z = 0. It
  spans the ego grid's heights over the whole map. Shells are voxelised as surfaces, solids filled,
  each shape on its own (:mod:`gpocc_env.voxels.rasterize`); overlaps go by :data:`OUTDOOR_PRIORITY`.
  Buildings are shells (walls and roof): nuScenes occupancy is reconstructed from LiDAR, which sees
  a building's facade, never its inside; vehicles, people, barriers, cones and vegetation are solid.
- Ego grid: yawed with the ego vehicle (x forward, y left, z up), centred on it; its heights are
  SurroundOcc's z range ``[-5, 3]`` m of the LiDAR frame, whose origin sits ``LIDAR_HEIGHT_M`` above the
  ground at the vehicle's centre. A voxel takes the static label of the scene-grid voxel holding its
  centre, or the class of the moving actor box holding its centre (actors win).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gpocc_env.core.classes import OutdoorClassId as C
from gpocc_env.core.config import StrictConfig
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.scenes.procedural.primitives import Geom
from gpocc_env.scenes.scene import PartKind
from gpocc_env.scenes.streets.actors import ActorTemplate, points_in_actors
from gpocc_env.voxels.rasterize import FACE_EPS, filled_voxels, surface_voxels
from gpocc_env.voxels.trace.raycast import flat_voxel_index

VOXEL_SIZE_M: float = 0.5
LIDAR_HEIGHT_M: float = 1.84  # nuScenes LIDAR_TOP above the ground (calibrated_sensor, ~1.84 m)
EGO_Z_RANGE_M: tuple[float, float] = (-5.0, 3.0)  # SurroundOcc's occupancy range in the LiDAR frame
SURROUNDOCC_SHAPE: tuple[int, int, int] = (200, 200, 16)  # [-50, 50] x [-50, 50] x [-5, 3] at 0.5 m
SMALL_SHAPE: tuple[int, int, int] = (100, 100, 16)  # [-25, 25] x [-25, 25] x [-5, 3] at 0.5 m

# Ascending: a later class wins a voxel claimed by several (the smaller, more specific thing wins).
OUTDOOR_PRIORITY: tuple[int, ...] = tuple(
    int(c)
    for c in (
        C.DRIVEABLE_SURFACE,
        C.OTHER_FLAT,
        C.TERRAIN,
        C.SIDEWALK,
        C.MANMADE,
        C.VEGETATION,
        C.BARRIER,
        C.TRAFFIC_CONE,
        C.TRAILER,
        C.TRUCK,
        C.BUS,
        C.CONSTRUCTION_VEHICLE,
        C.CAR,
        C.MOTORCYCLE,
        C.BICYCLE,
        C.PEDESTRIAN,
    )
)
_RANK = np.zeros(256, dtype=np.int64)
for _r, _c in enumerate(OUTDOOR_PRIORITY, start=1):
    _RANK[_c] = _r


@dataclass(frozen=True)
class EgoGridConfig(StrictConfig):
    """The ego-centred occupancy grid.

    Attributes:
        shape: ``(X, Y, Z)`` voxels: forward, left, up. ``(200, 200, 16)`` is SurroundOcc's / the paper's
            nuScenes grid; the default ``(100, 100, 16)`` covers [-25, 25] m around the vehicle.
        voxel_size: Voxel edge, metres.
        z_range: ``(bottom, top)`` of the grid in the LiDAR frame, metres; ``top - bottom`` must be
            ``Z * voxel_size``.
    """

    shape: tuple[int, int, int] = SMALL_SHAPE
    voxel_size: float = VOXEL_SIZE_M
    z_range: tuple[float, float] = EGO_Z_RANGE_M

    def __post_init__(self) -> None:
        shape = tuple(int(s) for s in self.shape)
        if len(shape) != 3 or min(shape) <= 0:
            raise ValueError(f"EgoGridConfig.shape must be 3 positive ints, got {self.shape}")
        object.__setattr__(self, "shape", shape)
        if not self.voxel_size > 0:
            raise ValueError(f"EgoGridConfig.voxel_size must be positive, got {self.voxel_size}")
        lo, hi = self.z_range
        if not math.isclose(hi - lo, shape[2] * self.voxel_size, abs_tol=1e-6):
            raise ValueError(
                f"EgoGridConfig: z_range {self.z_range} spans {hi - lo} m but {shape[2]} voxels of "
                f"{self.voxel_size} m span {shape[2] * self.voxel_size} m; make them agree"
            )

    def spec(self, x: float, y: float, yaw: float) -> VoxelGridSpec:
        """The grid of an ego vehicle at world ``(x, y)`` with heading ``yaw`` on the ground z = 0."""
        c, s = math.cos(yaw), math.sin(yaw)
        rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        half = np.array([self.shape[0], self.shape[1]]) * self.voxel_size / 2
        corner = np.array([-half[0], -half[1], LIDAR_HEIGHT_M + self.z_range[0]])
        origin = np.array([x, y, 0.0]) + rotation @ corner
        return VoxelGridSpec(origin, self.voxel_size, self.shape, rotation)  # type: ignore[arg-type]


def street_grid(
    bounds_xy: np.ndarray, voxel_size: float = VOXEL_SIZE_M
) -> VoxelGridSpec:  # bounds_xy: [2, 2]
    """The world-aligned scene grid over ``bounds_xy`` (min / max xy), heights -1.25 .. +5.25 m."""
    lo = np.floor(np.asarray(bounds_xy[0]) / voxel_size) * voxel_size - voxel_size
    hi = np.ceil(np.asarray(bounds_xy[1]) / voxel_size) * voxel_size + voxel_size
    z0, z1 = -1.25, LIDAR_HEIGHT_M + EGO_Z_RANGE_M[1] + 0.5
    nz = math.ceil((z1 - z0) / voxel_size)
    shape = (round((hi[0] - lo[0]) / voxel_size), round((hi[1] - lo[1]) / voxel_size), nz)
    return VoxelGridSpec(np.array([lo[0], lo[1], z0]), voxel_size, shape)


def voxelize_shapes(shapes: list[tuple[int, PartKind, Geom]], grid: VoxelGridSpec) -> np.ndarray:
    """``[X, Y, Z]`` uint8 labels of the static shapes on the world-aligned ``grid`` (priority rule)."""
    labels = np.zeros(grid.num_voxels, dtype=np.uint8)
    zmax = grid.origin[2] + grid.extent[2]
    for class_id in sorted({c for c, _, _ in shapes}, key=lambda c: _RANK[c]):
        for c, kind, geom in shapes:
            if c != class_id or geom.bounds[0, 2] >= zmax:
                continue
            idx = axis_aligned_box_voxels(geom, grid, kind)
            if idx is None:
                idx = shape_voxels(geom, grid, kind)
            labels[idx] = class_id
    return labels.reshape(grid.shape)


def shape_voxels(geom: Geom, grid: VoxelGridSpec, kind: PartKind) -> np.ndarray:
    """Flat voxel indices of one shape by the general voxeliser (:mod:`gpocc_env.voxels.rasterize`)."""
    if kind == "solid":
        return filled_voxels(geom.to_trimesh(), grid)
    return surface_voxels(geom.vertices, geom.faces, grid)


def axis_aligned_box_voxels(geom: Geom, grid: VoxelGridSpec, kind: PartKind) -> np.ndarray | None:
    """Flat indices of the voxels an axis-aligned box claims, or None when ``geom`` is no such box.

    Every voxel a box overlaps has its centre inside the box or meets its surface, so a solid box
    claims exactly the voxels it overlaps (faces on a voxel face go up, as in the voxeliser). A shell
    claims the overlapped voxels that meet its boundary: all of them but those lying strictly inside
    the box. The general voxeliser gives the same sets (tested) at ~100x the cost.
    """
    v = geom.vertices
    lo, hi = v.min(axis=0), v.max(axis=0)
    if len(v) != 8 or not np.all(np.isclose(v, lo) | np.isclose(v, hi)):
        return None
    g_lo_f = (lo - grid.origin) / grid.voxel_size
    g_hi_f = (hi - grid.origin) / grid.voxel_size
    g_lo = np.floor(g_lo_f + FACE_EPS).astype(np.int64)
    g_hi = np.floor(g_hi_f + FACE_EPS).astype(np.int64)
    _nx, ny, nz = grid.shape
    axes = [np.arange(max(a, 0), min(b, n - 1) + 1) for a, b, n in zip(g_lo, g_hi, grid.shape, strict=True)]
    if any(len(a) == 0 for a in axes):
        return np.zeros(0, dtype=np.int64)
    ii, jj, kk = np.meshgrid(*axes, indexing="ij")
    if kind == "shell":
        # Voxel [i, i + 1) lies strictly inside the box along an axis when lo < i and i + 1 < hi.
        interior = np.ones(ii.shape, dtype=bool)
        for idx, a, b in zip((ii, jj, kk), g_lo_f, g_hi_f, strict=True):
            interior &= (idx > a + FACE_EPS) & (idx + 1 < b - FACE_EPS)
        ii, jj, kk = ii[~interior], jj[~interior], kk[~interior]
    return ((ii * ny + jj) * nz + kk).reshape(-1)


def rasterize_actors(
    grid: VoxelGridSpec,
    templates: list[ActorTemplate],
    poses: np.ndarray,  # poses: [A, 3] world (x, y, yaw)
) -> tuple[np.ndarray, np.ndarray]:
    """``(flat voxel indices [M] int64, classes [M] uint8)`` of ``grid`` voxels whose centre is in an actor box.

    Only the columns within each actor's footprint circle are tested, so the cost is per actor, not per voxel.
    """
    idx_all, cls_all = [], []
    nx, ny, nz = grid.shape
    v = grid.voxel_size
    for tpl, pose in zip(templates, poses, strict=True):
        g = grid.world_to_grid(np.array([[pose[0], pose[1], 0.0]]))[0]
        r = tpl.radius / v + 1.0
        i0, i1 = max(int(g[0] - r), 0), min(int(g[0] + r) + 1, nx)
        j0, j1 = max(int(g[1] - r), 0), min(int(g[1] + r) + 1, ny)
        if i0 >= i1 or j0 >= j1:
            continue
        ii, jj, kk = np.meshgrid(np.arange(i0, i1), np.arange(j0, j1), np.arange(nz), indexing="ij")
        local = (np.stack([ii, jj, kk], axis=-1).reshape(-1, 3) + 0.5) * v
        world = local @ grid.rotation.T + grid.origin
        cls = points_in_actors(world, [tpl], pose[None])
        hit = cls > 0
        idx_all.append((ii.reshape(-1)[hit] * ny + jj.reshape(-1)[hit]) * nz + kk.reshape(-1)[hit])
        cls_all.append(cls[hit])
    if not idx_all:
        return np.zeros(0, np.int64), np.zeros(0, np.uint8)
    return np.concatenate(idx_all).astype(np.int64), np.concatenate(cls_all)


def sample_yawed(scene_grid: VoxelGridSpec, labels: np.ndarray, grid: VoxelGridSpec) -> np.ndarray:
    """``[X, Y, Z]`` uint8: ``labels`` (``[X', Y', Z']`` on ``scene_grid``) at ``grid``'s voxel centres, nearest voxel.

    ``grid`` must be yawed only and share the scene grid's voxel size (the ego grid): each of its
    columns then maps to one scene column and each layer to one scene layer, so the lookup is per
    column (``X * Y``), not per voxel. Centres outside the scene grid read 0.
    """
    _check_yawed(grid, scene_grid)
    nx, ny, nz = grid.shape
    v = grid.voxel_size
    u = (np.arange(nx) + 0.5) * v
    w = (np.arange(ny) + 0.5) * v
    r = grid.rotation
    wx = grid.origin[0] + r[0, 0] * u[:, None] + r[0, 1] * w[None, :]  # [X, Y] world x of the column centres
    wy = grid.origin[1] + r[1, 0] * u[:, None] + r[1, 1] * w[None, :]
    si = np.floor((wx - scene_grid.origin[0]) / v).astype(np.int64)
    sj = np.floor((wy - scene_grid.origin[1]) / v).astype(np.int64)
    sx, sy, sz = scene_grid.shape
    inside = (si >= 0) & (si < sx) & (sj >= 0) & (sj < sy)
    zc = grid.origin[2] + (np.arange(nz) + 0.5) * v
    sk = np.floor((zc - scene_grid.origin[2]) / v).astype(np.int64)
    k_ok = (sk >= 0) & (sk < sz)
    cols = labels[np.where(inside, si, 0), np.where(inside, sj, 0)]  # [X, Y, Z']
    out = cols[:, :, np.clip(sk, 0, sz - 1)]
    out[:, :, ~k_ok] = 0
    out[~inside] = 0
    return out


class EgoGroundTruth:
    """Samples the ground truth on the ego grid: static labels (nearest scene voxel) plus moving actors.

    Args:
        scene_grid: The world-aligned scene grid.
        static_labels: ``[X, Y, Z]`` uint8 labels of the static scene on it.
    """

    def __init__(self, scene_grid: VoxelGridSpec, static_labels: np.ndarray) -> None:
        if static_labels.shape != scene_grid.shape:
            raise ValueError(f"EgoGroundTruth: labels {static_labels.shape} != grid {scene_grid.shape}")
        self.scene_grid = scene_grid
        self._labels = static_labels

    def static_labels(self, grid: VoxelGridSpec) -> np.ndarray:
        """``[X, Y, Z]`` uint8 static labels at ``grid``'s voxel centres (:func:`sample_yawed`)."""
        return sample_yawed(self.scene_grid, self._labels, grid)

    def labels(self, grid: VoxelGridSpec, templates: list[ActorTemplate], poses: np.ndarray) -> np.ndarray:
        """``[X, Y, Z]`` uint8 ground truth on ``grid`` with the actors at ``poses`` (``[A, 3]``)."""
        out = self.static_labels(grid).reshape(-1)
        idx, cls = rasterize_actors(grid, templates, poses)
        out[idx] = cls
        return out.reshape(grid.shape)


def _check_yawed(grid: VoxelGridSpec, scene_grid: VoxelGridSpec) -> None:
    if not math.isclose(grid.voxel_size, scene_grid.voxel_size) or abs(grid.rotation[2, 2] - 1.0) > 1e-9:
        raise ValueError(
            "EgoGroundTruth: the ego grid must share the scene grid's voxel size and be yawed only"
        )


def static_labels_reference(
    scene_grid: VoxelGridSpec, static_labels: np.ndarray, grid: VoxelGridSpec
) -> np.ndarray:
    """Per-voxel version of :meth:`EgoGroundTruth.static_labels` through the voxel centres (for tests)."""
    flat = flat_voxel_index(scene_grid, grid.centers().reshape(-1, 3))
    out = np.where(flat >= 0, static_labels.reshape(-1)[np.maximum(flat, 0)], 0).astype(np.uint8)
    return out.reshape(grid.shape)
