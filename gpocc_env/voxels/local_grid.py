"""Per-pose ground truth: the local grid's labels and the frustum / observed masks (docs/architecture.md §3 "Metrics").

- :func:`sample_local_grid`: labels of a (yawed) local grid looked up in the scene grid, voxel
  centre to the scene voxel holding it (nearest voxel centre); 255 outside the scene grid.
- :func:`frustum_mask`: voxels whose centre projects inside the image at z > 0 (the monocular
  Occ-ScanNet protocol scores these).
- :func:`observed_mask`: voxels on or in front of the first hit along their pixel's ray: the centre
  projects into a pixel with depth > 0 and its z-depth is at most that depth + half a voxel.

The fast versions exploit that a voxel centre is an affine function of its index: any affine map
of the centres (to the camera frame, to another grid) is the sum of three per-axis terms, so the
per-voxel work is a few additions. :func:`observed_mask` also only projects the crop of the grid
inside the box spanned by the camera and its depth hits, since nothing outside it can be in front
of a hit. The ``*_reference`` functions are the plain per-voxel definitions, for the tests.
"""

from __future__ import annotations

import functools

import numpy as np

from gpocc_env.core.camera import CameraIntrinsics, pixel_rays
from gpocc_env.core.classes import IGNORE
from gpocc_env.core.grid import VoxelGridSpec, local_grid_for_pose
from gpocc_env.voxels.scene_grid import SceneOccupancy

__all__ = [
    "frustum_mask",
    "frustum_mask_reference",
    "local_grid_for_pose",
    "observed_mask",
    "observed_mask_reference",
    "sample_local_grid",
    "sample_local_grid_reference",
]


def _affine_of_centres(
    grid: VoxelGridSpec,
    lo: np.ndarray,  # [3] first voxel index of the crop
    hi: np.ndarray,  # [3] one past the last
    M: np.ndarray,  # [3, 3] linear part, applied to grid-frame metres
    b: np.ndarray,  # [3] offset
    dtype: type = np.float64,
) -> list[np.ndarray]:
    """``M @ centre_grid + b`` for every voxel of the crop, as three ``[nx, ny, nz]`` components."""
    axes = [(np.arange(lo[a], hi[a], dtype=np.float64) + 0.5) * grid.voxel_size for a in range(3)]
    out = []
    for r in range(3):
        # Sum the two short axes first (small array), then broadcast over the third: one big add.
        yz = ((M[r, 1] * axes[1])[:, None] + (M[r, 2] * axes[2])[None, :] + b[r]).astype(dtype)
        out.append((M[r, 0] * axes[0]).astype(dtype)[:, None, None] + yz[None])
    return out


def _project_crop(
    grid: VoxelGridSpec,
    lo: np.ndarray,
    hi: np.ndarray,
    intrinsics: CameraIntrinsics,
    cam_to_world: np.ndarray,  # [4, 4] OpenCV camera to world
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat pixel index (row-major, 0 where outside), z-depth and in-image flag of the crop's voxel centres.

    float32 (the env calls this every step): centres are metres from the camera, so rounding moves
    a projection by ~1e-5 pixel; the tests compare with the float64 per-voxel reference.
    """
    pose = np.asarray(cam_to_world, dtype=np.float64)
    r_wc = pose[:3, :3].T
    M = r_wc @ grid.rotation
    b = r_wc @ (grid.origin - pose[:3, 3])
    # Pixel coordinates directly: u * z = fx * x + cx * z, v * z = fy * y + cy * z.
    K = intrinsics.matrix @ M
    kb = intrinsics.matrix @ b
    uz, vz, z = _affine_of_centres(grid, lo, hi, K, kb, dtype=np.float32)
    front = z > 0
    inv_z = np.reciprocal(z, where=front, out=np.zeros_like(z))
    u = uz * inv_z
    v = vz * inv_z
    inside = front & (u >= 0) & (u < intrinsics.width) & (v >= 0) & (v < intrinsics.height)
    pix = v.astype(np.int32) * np.int32(intrinsics.width) + u.astype(np.int32)
    pix[~inside] = 0
    return pix, z, inside


@functools.lru_cache(maxsize=16)
def _rays_z1(intrinsics: CameraIntrinsics) -> np.ndarray:
    """``[H * W, 3]`` float32 camera rays with z = 1 through the pixel centres (row-major), cached."""
    rays = pixel_rays(intrinsics, normalize=False).reshape(-1, 3).astype(np.float32)
    rays.setflags(write=False)
    return rays


def _full_range(grid: VoxelGridSpec) -> tuple[np.ndarray, np.ndarray]:
    return np.zeros(3, dtype=np.int64), np.asarray(grid.shape, dtype=np.int64)


def _crop_around(grid: VoxelGridSpec, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index range of the grid voxels within one voxel of the box around ``points`` (``[N, 3]`` world)."""
    g = grid.world_to_grid(points)
    shape = np.asarray(grid.shape, dtype=np.int64)
    lo = np.clip(np.floor(g.min(axis=0)).astype(np.int64) - 1, 0, shape)
    hi = np.clip(np.ceil(g.max(axis=0)).astype(np.int64) + 1, 0, shape)
    return lo, np.maximum(hi, lo)


def _check_pose(cam_to_world: np.ndarray, fn: str) -> np.ndarray:
    pose = np.asarray(cam_to_world, dtype=np.float64)
    if pose.shape != (4, 4):
        raise ValueError(f"{fn}: cam_to_world must be 4x4, got shape {pose.shape}")
    return pose


def frustum_mask(
    grid: VoxelGridSpec,
    intrinsics: CameraIntrinsics,
    cam_to_world: np.ndarray,  # [4, 4] OpenCV camera to world
    max_depth: float | None = None,
) -> np.ndarray:
    """``[X, Y, Z]`` bool: voxel centres that project inside the image at 0 < z (<= ``max_depth``)."""
    pose = _check_pose(cam_to_world, "frustum_mask")
    lo, hi = _full_range(grid)
    if max_depth is not None:
        if not max_depth > 0:
            raise ValueError(f"frustum_mask: max_depth must be positive, got {max_depth}")
        w, h = intrinsics.width, intrinsics.height
        corners = np.array([[0, 0], [w, 0], [0, h], [w, h]], dtype=np.float64)
        rays = np.stack(
            [
                (corners[:, 0] - intrinsics.cx) / intrinsics.fx,
                (corners[:, 1] - intrinsics.cy) / intrinsics.fy,
                np.ones(4),
            ],
            axis=1,
        )
        pts = np.concatenate([np.zeros((1, 3)), rays * max_depth]) @ pose[:3, :3].T + pose[:3, 3]
        lo, hi = _crop_around(grid, pts)
    mask = np.zeros(grid.shape, dtype=bool)
    if np.any(hi <= lo):
        return mask
    _, z, inside = _project_crop(grid, lo, hi, intrinsics, pose)
    if max_depth is not None:
        inside &= z <= max_depth
    mask[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = inside
    return mask


def observed_mask(
    grid: VoxelGridSpec,
    depth: np.ndarray,  # [H, W] z-depth, metres, 0 = no hit
    intrinsics: CameraIntrinsics,
    cam_to_world: np.ndarray,  # [4, 4] OpenCV camera to world
) -> np.ndarray:
    """``[X, Y, Z]`` bool: voxels on or in front of the first surface hit along their pixel's ray."""
    pose = _check_pose(cam_to_world, "observed_mask")
    depth = np.asarray(depth)
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise ValueError(
            f"observed_mask: depth shape {depth.shape} != intrinsics image size "
            f"({intrinsics.height}, {intrinsics.width})"
        )
    mask = np.zeros(grid.shape, dtype=bool)
    flat_depth = np.ascontiguousarray(depth, dtype=np.float32).reshape(-1)
    valid = flat_depth > 0
    if not valid.any():
        return mask
    hits_cam = _rays_z1(intrinsics)[valid] * flat_depth[valid][:, None]  # [N, 3] camera
    # Grid coordinates of the hits, then the crop: nothing outside their box (and the camera's)
    # can lie in front of a hit.
    M = (grid.rotation.T @ pose[:3, :3] / grid.voxel_size).astype(np.float32)
    b = grid.rotation.T @ (pose[:3, 3] - grid.origin) / grid.voxel_size
    g = hits_cam @ M.T
    g_min = np.minimum(g.min(axis=0) + b, b)
    g_max = np.maximum(g.max(axis=0) + b, b)
    shape = np.asarray(grid.shape, dtype=np.int64)
    lo = np.clip(np.floor(g_min).astype(np.int64) - 1, 0, shape)
    hi = np.maximum(np.clip(np.ceil(g_max).astype(np.int64) + 1, 0, shape), lo)
    if np.any(hi <= lo):
        return mask
    pix, z, inside = _project_crop(grid, lo, hi, intrinsics, pose)
    d = flat_depth[pix]  # outside voxels read pixel 0: masked by `inside`
    observed = inside & (d > 0) & (z <= d + np.float32(0.5 * grid.voxel_size))
    mask[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = observed
    return mask


def sample_local_grid(occ: SceneOccupancy, local: VoxelGridSpec) -> np.ndarray:
    """``local.shape`` uint8 labels: each local voxel takes the scene voxel holding its centre; 255 outside."""
    sg = occ.grid
    if not np.isclose(local.voxel_size, sg.voxel_size):
        raise ValueError(
            f"sample_local_grid: local voxel size {local.voxel_size} != scene voxel size {sg.voxel_size}; "
            "nearest-centre lookup needs equal sizes"
        )
    # Scene-grid continuous coordinates of the local centres: (R_s^T (R_l c + o_l - o_s)) / vs.
    M = sg.rotation.T @ local.rotation / sg.voxel_size
    b = sg.rotation.T @ (local.origin - sg.origin) / sg.voxel_size
    lo, hi = _full_range(local)
    gi, gj, gk = (np.floor(c).astype(np.int32) for c in _affine_of_centres(local, lo, hi, M, b))
    X, Y, Z = sg.shape
    inside = (gi >= 0) & (gi < X) & (gj >= 0) & (gj < Y) & (gk >= 0) & (gk < Z)
    flat = (gi * np.int32(Y) + gj) * np.int32(Z) + gk
    flat[~inside] = 0
    out = occ.labels.reshape(-1)[flat]
    out[~inside] = IGNORE
    return out


# --- slow references (per-voxel definitions) ------------------------------------------------------


def _project_point(
    p_world: np.ndarray, intrinsics: CameraIntrinsics, pose: np.ndarray
) -> tuple[int, int, float, bool]:
    p = pose[:3, :3].T @ (p_world - pose[:3, 3])
    if p[2] <= 0:
        return -1, -1, float(p[2]), False
    u = intrinsics.fx * p[0] / p[2] + intrinsics.cx
    v = intrinsics.fy * p[1] / p[2] + intrinsics.cy
    ok = 0 <= u < intrinsics.width and 0 <= v < intrinsics.height
    return int(np.floor(u)), int(np.floor(v)), float(p[2]), ok


def frustum_mask_reference(
    grid: VoxelGridSpec,
    intrinsics: CameraIntrinsics,
    cam_to_world: np.ndarray,
    max_depth: float | None = None,
) -> np.ndarray:
    """Per-voxel loop version of :func:`frustum_mask`."""
    pose = np.asarray(cam_to_world, dtype=np.float64)
    centres = grid.centers()
    mask = np.zeros(grid.shape, dtype=bool)
    for idx in np.ndindex(*grid.shape):
        _, _, z, ok = _project_point(centres[idx], intrinsics, pose)
        mask[idx] = ok and (max_depth is None or z <= max_depth)
    return mask


def observed_mask_reference(
    grid: VoxelGridSpec, depth: np.ndarray, intrinsics: CameraIntrinsics, cam_to_world: np.ndarray
) -> np.ndarray:
    """Per-voxel loop version of :func:`observed_mask`."""
    pose = np.asarray(cam_to_world, dtype=np.float64)
    centres = grid.centers()
    mask = np.zeros(grid.shape, dtype=bool)
    for idx in np.ndindex(*grid.shape):
        u, v, z, ok = _project_point(centres[idx], intrinsics, pose)
        mask[idx] = ok and depth[v, u] > 0 and z <= depth[v, u] + 0.5 * grid.voxel_size
    return mask


def sample_local_grid_reference(occ: SceneOccupancy, local: VoxelGridSpec) -> np.ndarray:
    """Per-voxel loop version of :func:`sample_local_grid`."""
    centres = local.centers()
    out = np.full(local.shape, IGNORE, dtype=np.uint8)
    for idx in np.ndindex(*local.shape):
        ijk, ok = occ.grid.world_to_index(centres[idx][None])
        if ok[0]:
            out[idx] = occ.labels[tuple(ijk[0])]
    return out
