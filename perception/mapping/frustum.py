"""Which voxels a frame observed, and which points it saw as free space, from its predicted depth.

A voxel counts as observed by a frame when its centre projects inside the image with z > 0 and lies
no farther along its ray than the predicted surface at that pixel plus ``margin`` (seen as free
space up to the surface, and the surface itself). Only the voxels of the grid inside the bounding
box of the frustum (capped at the largest predicted range) are tested, so the cost follows the
frustum, not the scene.

A point lies in the frame's *free space* (:func:`in_free_space`, the learned mapper's optional
free-space carving) when it projects inside the image with z > 0 and lies more than ``margin``
in front of every predicted surface of the 3 x 3 range cells around its own: at a depth edge a
cell's range belongs to the nearer or the farther surface, and the minimum keeps a point just in
front of the farther one from being carved because of a blurred edge.
"""

from __future__ import annotations

import numpy as np

from gpocc_env.core.camera import CameraIntrinsics
from gpocc_env.core.grid import VoxelGridSpec


def _frustum_box(
    grid: VoxelGridSpec, intrinsics: CameraIntrinsics, cam_to_world: np.ndarray, far: float
) -> tuple[np.ndarray, np.ndarray]:
    """Voxel index range ``[lo, hi)`` of ``grid`` covering the frustum up to range ``far``."""
    us = np.linspace(0.0, intrinsics.width, 9)
    vs = np.linspace(0.0, intrinsics.height, 9)
    uu, vv = np.meshgrid(us, vs)
    rays = np.stack(
        [(uu - intrinsics.cx) / intrinsics.fx, (vv - intrinsics.cy) / intrinsics.fy, np.ones_like(uu)], -1
    )
    rays = rays.reshape(-1, 3) / np.linalg.norm(rays.reshape(-1, 3), axis=-1, keepdims=True)
    pts = np.concatenate([np.zeros((1, 3)), far * rays]) @ cam_to_world[:3, :3].T + cam_to_world[:3, 3]
    g = grid.world_to_grid(pts)
    lo = np.floor(g.min(0)).astype(np.int64) - 2  # the 9 x 9 samples under-cover the spherical cap a little
    hi = np.ceil(g.max(0)).astype(np.int64) + 2
    return np.clip(lo, 0, grid.shape), np.clip(hi, 0, grid.shape)


def _project_to_range_cells(
    points: np.ndarray,  # [N, 3] world
    intrinsics: CameraIntrinsics,  # full-resolution intrinsics of the frame
    cam_to_world: np.ndarray,  # [4, 4] OpenCV camera to world
    h: int,
    w: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # -> ([N] m, [N] bool, [N] int64, [N] int64)
    """``(distance to the camera, projects into the image with z > 0, row, column)`` of each point;
    row and column index an ``h x w`` range map over the image (clipped where not inside)."""
    return _camera_points_to_range_cells(
        (points - cam_to_world[:3, 3]) @ cam_to_world[:3, :3],
        intrinsics,
        h,
        w,  # world -> camera: R^T (x - t)
    )


def _camera_points_to_range_cells(
    p: np.ndarray,  # [N, 3] camera (OpenCV)
    intrinsics: CameraIntrinsics,
    h: int,
    w: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # -> as _project_to_range_cells
    z = p[:, 2]
    front = z > 1e-6
    safe_z = np.where(front, z, 1.0)
    u = np.where(front, intrinsics.fx * p[:, 0] / safe_z + intrinsics.cx, -1.0)
    v = np.where(front, intrinsics.fy * p[:, 1] / safe_z + intrinsics.cy, -1.0)
    inside = front & (u >= 0) & (u < intrinsics.width) & (v >= 0) & (v < intrinsics.height)
    uq = np.clip((u * w / intrinsics.width).astype(np.int64), 0, w - 1)
    vq = np.clip((v * h / intrinsics.height).astype(np.int64), 0, h - 1)
    return np.linalg.norm(p, axis=-1), inside, vq, uq


def frustum_observed_indices(
    grid: VoxelGridSpec,
    intrinsics: CameraIntrinsics,  # full-resolution intrinsics of the frame
    cam_to_world: np.ndarray,  # [4, 4] OpenCV camera to world
    range_map: np.ndarray,  # [h, w] range along the ray, metres, at 1 / (W / w) of the image resolution
    margin: float,
    skip: np.ndarray | None = None,  # [X, Y, Z] bool voxels not to test (e.g. already observed)
) -> np.ndarray:  # -> [M] int64 flat (C-order) indices into grid
    """Flat indices of the voxels of ``grid`` that the frame observed (see the module docstring).

    With ``skip`` only the other voxels are tested (and returned): the evidence accumulates, so a
    voxel observed before need not be projected again, and the float work follows what is new.
    """
    h, w = range_map.shape
    far = float(range_map.max()) + margin
    lo, hi = _frustum_box(grid, intrinsics, cam_to_world, far)
    if np.any(hi <= lo):
        return np.zeros(0, dtype=np.int64)
    if skip is None:
        local = np.indices(tuple(hi - lo)).reshape(3, -1).T
    else:
        local = np.argwhere(~skip[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]])
    # voxel index -> camera frame in one affine map: centre = (idx + 1/2) v R_g^T + o, p = R_c^T (centre - t)
    rot = cam_to_world[:3, :3]
    linear = grid.voxel_size * (grid.rotation.T @ rot)  # [3, 3] acting on row vectors of indices
    offset = (0.5 * grid.voxel_size * grid.rotation.sum(1) + grid.origin - cam_to_world[:3, 3]) @ rot
    offset = offset + lo @ linear  # the box's corner: the local indices need no shift
    dist, inside, vq, uq = _camera_points_to_range_cells(local @ linear + offset, intrinsics, h, w)
    seen = inside & (dist <= range_map[vq, uq] + margin)
    return np.ravel_multi_index((local[seen] + lo).T, grid.shape).astype(np.int64)


def frustum_observed_reference(
    grid: VoxelGridSpec,
    intrinsics: CameraIntrinsics,
    cam_to_world: np.ndarray,
    range_map: np.ndarray,
    margin: float,
) -> np.ndarray:  # -> [X, Y, Z] bool
    """Every voxel of the grid tested, no bounding box (slow; tests only)."""
    h, w = range_map.shape
    centres = grid.centers().reshape(-1, 3)
    p = (centres - cam_to_world[:3, 3]) @ cam_to_world[:3, :3]
    out = np.zeros(len(centres), dtype=bool)
    for i, (x, y, z) in enumerate(p):
        if z <= 1e-6:
            continue
        u, v = intrinsics.fx * x / z + intrinsics.cx, intrinsics.fy * y / z + intrinsics.cy
        if 0 <= u < intrinsics.width and 0 <= v < intrinsics.height:
            r = range_map[int(v * h / intrinsics.height), int(u * w / intrinsics.width)]
            out[i] = np.sqrt(x * x + y * y + z * z) <= r + margin
    return out.reshape(grid.shape)


def _min_filter3(a: np.ndarray) -> np.ndarray:  # [h, w] -> [h, w], minimum over the 3 x 3 neighbourhood
    p = np.pad(a, 1, mode="edge")
    h, w = a.shape
    return np.min([p[i : i + h, j : j + w] for i in range(3) for j in range(3)], axis=0)


def in_free_space(
    points: np.ndarray,  # [N, 3] world
    intrinsics: CameraIntrinsics,  # full-resolution intrinsics of the frame
    cam_to_world: np.ndarray,  # [4, 4] OpenCV camera to world
    range_map: np.ndarray,  # [h, w] range along the ray, metres, at 1 / (W / w) of the image resolution
    margin: float,
) -> np.ndarray:  # -> [N] bool
    """Which points the frame saw as free space (see the module docstring)."""
    h, w = range_map.shape
    nearest = _min_filter3(np.asarray(range_map, dtype=np.float64))
    dist, inside, vq, uq = _project_to_range_cells(
        np.asarray(points, dtype=np.float64), intrinsics, cam_to_world, h, w
    )
    return inside & (dist < nearest[vq, uq] - margin)


def in_free_space_reference(
    points: np.ndarray,
    intrinsics: CameraIntrinsics,
    cam_to_world: np.ndarray,
    range_map: np.ndarray,
    margin: float,
) -> np.ndarray:  # -> [N] bool
    """One point and one neighbourhood at a time (slow; tests only)."""
    h, w = range_map.shape
    out = np.zeros(len(points), dtype=bool)
    for i, q in enumerate(np.asarray(points, dtype=np.float64)):
        x, y, z = (q - cam_to_world[:3, 3]) @ cam_to_world[:3, :3]
        if z <= 1e-6:
            continue
        u, v = intrinsics.fx * x / z + intrinsics.cx, intrinsics.fy * y / z + intrinsics.cy
        if not (0 <= u < intrinsics.width and 0 <= v < intrinsics.height):
            continue
        r, c = int(v * h / intrinsics.height), int(u * w / intrinsics.width)
        window = range_map[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2]
        out[i] = np.sqrt(x * x + y * y + z * z) < float(window.min()) - margin
    return out
