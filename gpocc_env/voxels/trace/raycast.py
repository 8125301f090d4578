"""Which scene-grid voxels one depth frame observes: surface hits and the free space in front of them.

The reference of the env's frame trace: :class:`~gpocc_env.voxels.trace.reference.NumpyVoxelTrace`
accumulates these per-frame results for coverage and the oracle mapper, so that "observed" means one
thing; the GL tracer (:mod:`.gl`) runs the same trace in a compute shader.

- Hits: every pixel with depth > 0 is back-projected (full resolution). A surface lying exactly on
  a voxel face (walls on round coordinates) belongs, as in the ground-truth voxelizer (``floor`` of
  the voxel coordinate), to the voxel on the face's positive side; back-projected points scatter
  around the face by float error, so they are shifted by ``hit_snap_m`` along +x, +y, +z before
  flooring (far below the voxel size, far above the depth error).
- Free space: the rays of every ``pixel_stride``-th pixel are sampled every ``free_step_m`` from the
  camera up to ``free_margin_m`` before the hit; those voxels were seen through, hence empty. Pixels
  with no hit (depth 0: beyond ``zfar``) add no free space: how far is unknown.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from gpocc_env.core.camera import CameraIntrinsics, pixel_rays
from gpocc_env.core.config import StrictConfig, is_int
from gpocc_env.core.grid import VoxelGridSpec


@dataclass(frozen=True)
class RayCastConfig(StrictConfig):
    """How densely a frame is traced.

    Attributes:
        pixel_stride: Free space is traced for every ``pixel_stride``-th pixel in u and v (hits use all).
        free_step_m: Spacing of the free-space samples along a ray, metres (None: one voxel).
        free_margin_m: Free samples stop this far before the hit, metres (None: half a voxel).
        hit_snap_m: Hits within this distance below a voxel face go to the voxel above it, metres.
    """

    pixel_stride: int = 4
    free_step_m: float | None = None
    free_margin_m: float | None = None
    hit_snap_m: float = 1e-3

    def __post_init__(self) -> None:
        if not (is_int(self.pixel_stride) and self.pixel_stride >= 1):
            raise ValueError(f"RayCastConfig.pixel_stride must be an int >= 1, got {self.pixel_stride!r}")
        for name in ("free_step_m", "free_margin_m"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise ValueError(f"RayCastConfig.{name} must be positive or None, got {v!r}")
        if not 0.0 <= self.hit_snap_m < 0.01:
            raise ValueError(f"RayCastConfig.hit_snap_m must be in [0, 0.01), got {self.hit_snap_m}")


@dataclass(frozen=True)
class FrameVoxels:
    """What one frame observed on a grid (flat C-order voxel indices into ``grid.shape``).

    Attributes:
        hit_points: ``[N, 3]`` world surface points of all pixels with depth > 0.
        hit_pixels: ``[N]`` int64 row-major flat pixel index (``v * W + u``) of each hit.
        hit_index: ``[N]`` int64 flat voxel index of each hit, -1 where the point is outside the grid.
        free_index: ``[M]`` int64 flat indices of voxels crossed by free-space samples (inside the grid).
    """

    hit_points: np.ndarray
    hit_pixels: np.ndarray
    hit_index: np.ndarray
    free_index: np.ndarray


@functools.lru_cache(maxsize=16)
def _unit_rays(intrinsics: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    """``([H*W, 3] unit rays, [H*W] range per metre of z-depth)``, camera frame, row-major, cached per camera."""
    rays_z1 = pixel_rays(intrinsics, normalize=False).reshape(-1, 3)
    norm = np.linalg.norm(rays_z1, axis=-1)
    unit = rays_z1 / norm[:, None]
    unit.setflags(write=False)
    norm.setflags(write=False)
    return unit, norm


@functools.lru_cache(maxsize=16)
def _strided_pixels(intrinsics: CameraIntrinsics, stride: int) -> np.ndarray:
    """``[R]`` flat indices of every ``stride``-th pixel in u and v (centred in each stride block)."""
    v = np.arange(stride // 2, intrinsics.height, stride)
    u = np.arange(stride // 2, intrinsics.width, stride)
    flat = (v[:, None] * intrinsics.width + u[None, :]).ravel()
    flat.setflags(write=False)
    return flat


@functools.lru_cache(maxsize=64)
def _world_aligned(grid: VoxelGridSpec) -> bool:
    return bool(np.array_equal(grid.rotation, np.eye(3)))


def flat_voxel_index(grid: VoxelGridSpec, points: np.ndarray) -> np.ndarray:  # points: [N, 3] world
    """``[N]`` int64 C-order flat voxel index of world points, -1 outside the grid."""
    if _world_aligned(grid):  # the world-aligned scene grid: skip the rotation
        coords = (points - grid.origin) * (1.0 / grid.voxel_size)
    else:
        coords = grid.world_to_grid(points)
    return _flatten(np.floor(coords).astype(np.int64), grid.shape)


def _flatten(idx: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:  # idx: [..., 3] int
    """C-order flat index of integer voxel coordinates, -1 outside ``shape``."""
    nx, ny, nz = shape
    i, j, k = idx[..., 0], idx[..., 1], idx[..., 2]
    inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny) & (k >= 0) & (k < nz)
    flat = (i.astype(np.int64) * ny + j) * nz + k
    flat[~inside] = -1
    return flat


def cast_frame(
    depth: np.ndarray,  # [H, W] float32 z-depth, metres, 0 = no hit
    intrinsics: CameraIntrinsics,
    cam_to_world: np.ndarray,  # [4, 4] OpenCV camera to world
    grid: VoxelGridSpec,
    config: RayCastConfig,
) -> FrameVoxels:
    """Trace one depth frame on ``grid`` (see the module docstring)."""
    depth = np.asarray(depth)
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise ValueError(
            f"cast_frame: depth has shape {depth.shape}, the intrinsics say {(intrinsics.height, intrinsics.width)}"
        )
    unit, norm = _unit_rays(intrinsics)
    pose = np.asarray(cam_to_world, dtype=np.float64)
    R, t = pose[:3, :3], pose[:3, 3]
    depth_flat = depth.reshape(-1)

    hit_pixels = np.flatnonzero(depth_flat > 0)
    rng = depth_flat[hit_pixels] * norm[hit_pixels]  # [N] range along the unit ray
    hit_points = t + (unit[hit_pixels] * rng[:, None]) @ R.T  # [N, 3] world
    hit_index = flat_voxel_index(grid, hit_points + config.hit_snap_m)

    step = config.free_step_m or grid.voxel_size
    margin = config.free_margin_m if config.free_margin_m is not None else 0.5 * grid.voxel_size
    sub = _strided_pixels(intrinsics, config.pixel_stride)
    free_len = depth_flat[sub] * norm[sub] - margin  # [R]
    keep = free_len > 0
    if np.any(keep):
        free_len = free_len[keep].astype(np.float32)
        # Grid coordinates of a sample: c0 + dist * dir / voxel (c0: the camera in voxel units).
        dirs_g = ((unit[sub[keep]] @ R.T) @ grid.rotation / grid.voxel_size).astype(np.float32)  # [R, 3]
        c0 = (((t - grid.origin) @ grid.rotation) / grid.voxel_size).astype(np.float32)  # [3]
        # Sample k of a ray sits at (k + 0.5) * step; a ray of free length L has ceil(L / step - 0.5) of them.
        counts = np.maximum(np.ceil(free_len / step - 0.5).astype(np.int64), 0)  # [R]
        ray_i = np.repeat(np.arange(len(counts)), counts)  # [M]
        k = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)  # [M]
        dist = (k.astype(np.float32) + 0.5) * np.float32(step)  # [M]
        flat = _flatten(np.floor(c0 + dirs_g[ray_i] * dist[:, None]).astype(np.int32), grid.shape)  # [M]
        free_index = flat[flat >= 0]
    else:
        free_index = np.zeros(0, dtype=np.int64)
    return FrameVoxels(hit_points, hit_pixels, hit_index, free_index)
