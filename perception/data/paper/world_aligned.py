"""Our sequences as the paper's layouts can hold them: world-aligned local grids, JPEG RGB, millimetre depth.

Occ-ScanNet and EmbodiedOcc-ScanNet place each frame's 60 x 60 x 36 grid axis-aligned in the world
frame (``voxel_origin`` + index * 0.08, the loaders' ``vox2pix``), while our local grid turns with
the camera's heading (docs/architecture.md §3 "Voxel size" / "Scene grid"). An exported frame therefore gets the world-aligned
grid centred (in x, y) on the centre of our local grid, starting at the same height (the floor
under the camera), its origin snapped to the scene grid's lattice so that every local voxel is one
scene voxel; its labels are sampled from the scene ground truth and its frustum mask recomputed.
RGB goes through JPEG and depth through millimetres, as the files store them.

:func:`paper_sequence` gives exactly the arrays a reader of the exported files returns, which is
what the round trip compares.
"""

from __future__ import annotations

import numpy as np

from gpocc_env.core.camera import CameraIntrinsics
from gpocc_env.core.grid import LOCAL_GRID_SHAPE, VOXEL_SIZE, VoxelGridSpec
from gpocc_env.voxels import SceneOccupancy, frustum_mask, sample_local_grid
from perception.data.paper.layout_io import depth_to_mm, jpeg_roundtrip
from perception.data.sequence import grid_from_transform


def scene_grid_of(arrays: dict[str, np.ndarray]) -> VoxelGridSpec:
    shape = tuple(int(s) for s in arrays["scene_shape"])
    return grid_from_transform(arrays["scene_grid_to_world"], shape, VOXEL_SIZE)  # type: ignore[arg-type]


def world_aligned_grid(
    local_grid_to_world: np.ndarray,  # [4, 4] our (yawed) local grid frame to world
    scene_grid: VoxelGridSpec,
) -> VoxelGridSpec:
    """The world-aligned 60 x 60 x 36 grid of the same frame (see the module docstring)."""
    half = np.asarray(LOCAL_GRID_SHAPE, dtype=np.float64) * VOXEL_SIZE / 2.0
    g = np.asarray(local_grid_to_world, dtype=np.float64)
    centre = g[:3, :3] @ half + g[:3, 3]
    corner = np.array([centre[0] - half[0], centre[1] - half[1], g[2, 3]])
    steps = np.round((corner - scene_grid.origin) / VOXEL_SIZE)
    return VoxelGridSpec(scene_grid.origin + steps * VOXEL_SIZE, VOXEL_SIZE, LOCAL_GRID_SHAPE)


def intrinsics_of(k: np.ndarray, height: int, width: int) -> CameraIntrinsics:  # k: [3, 3] ours
    return CameraIntrinsics.from_matrix(np.asarray(k, dtype=np.float64), width, height)


def paper_sequence(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``arrays`` (one of our sequences) with world-aligned local grids and the layouts' quantisation."""
    scene_grid = scene_grid_of(arrays)
    occ = SceneOccupancy(scene_grid, np.asarray(arrays["scene_labels"], dtype=np.uint8))
    out = dict(arrays)
    g2w, labels, frustum, rgb, depth = [], [], [], [], []
    t, h, w = arrays["depth"].shape
    for i in range(t):
        grid = world_aligned_grid(arrays["local_grid_to_world"][i], scene_grid)
        intr = intrinsics_of(arrays["intrinsics"][i], h, w)
        pose = np.asarray(arrays["cam_to_world"][i], dtype=np.float64)
        g2w.append(grid.grid_to_world)
        labels.append(sample_local_grid(occ, grid))
        frustum.append(np.packbits(frustum_mask(grid, intr, pose).reshape(-1)))
        rgb.append(jpeg_roundtrip(arrays["rgb"][i]))
        depth.append(depth_to_mm(arrays["depth"][i]).astype(np.float64) / 1000.0)
    out["local_grid_to_world"] = np.stack(g2w).astype(np.float64)
    out["local_labels"] = np.stack(labels).astype(np.uint8)
    out["frustum_bits"] = np.stack(frustum).astype(np.uint8)
    out["rgb"] = np.stack(rgb).astype(np.uint8)
    out["depth"] = np.stack(depth).astype(np.float32)
    return out


def frustum_bits(grid: VoxelGridSpec, k: np.ndarray, pose: np.ndarray, height: int, width: int) -> np.ndarray:
    """``[ceil(N / 8)]`` packed frustum mask of ``grid`` for one frame (our rule: voxel centres)."""
    return np.packbits(frustum_mask(grid, intrinsics_of(k, height, width), pose).reshape(-1))
