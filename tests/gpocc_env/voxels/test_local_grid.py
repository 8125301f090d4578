"""Local-grid sampling and frustum / observed masks against per-voxel references."""

from __future__ import annotations

import numpy as np
import pytest

from gpocc_env.core.camera import CameraIntrinsics, backproject_depth, pose_from_yaw_pitch
from gpocc_env.core.classes import IGNORE
from gpocc_env.core.grid import VoxelGridSpec, local_grid_for_pose
from gpocc_env.render import RenderConfig, SceneRenderer
from gpocc_env.render.demo_room import box_room_scene
from gpocc_env.voxels import frustum_mask, observed_mask, sample_local_grid, voxelize_scene
from gpocc_env.voxels.local_grid import (
    frustum_mask_reference,
    observed_mask_reference,
    sample_local_grid_reference,
)

INTR = CameraIntrinsics.from_hfov(90.0, 32, 24)


@pytest.fixture(scope="module")
def room():
    return box_room_scene()


@pytest.fixture(scope="module")
def occ(room):
    return voxelize_scene(room, cache=False)


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    return pose_from_yaw_pitch(
        [rng.uniform(0.8, 4.2), rng.uniform(0.8, 3.2), rng.uniform(0.8, 1.6)],
        rng.uniform(-np.pi, np.pi),
        rng.uniform(-0.6, 0.3),
    )


def _small_grid(rng: np.random.Generator, rotated: bool, pose: np.ndarray) -> VoxelGridSpec:
    """A 22 x 20 x 14 grid centred just ahead of the camera: part in view, part outside and behind."""
    yaw = rng.uniform(-np.pi, np.pi) if rotated else 0.0
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    shape = (22, 20, 14)
    centre = pose[:3, 3] + rng.uniform(0.4, 0.9) * pose[:3, 2] + rng.uniform(-0.3, 0.3, 3)
    return VoxelGridSpec(centre - rot @ (np.array(shape) * 0.04), 0.08, shape, rot)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sample_local_grid_matches_reference(occ, seed):
    rng = np.random.default_rng(seed)
    pose = _random_pose(rng)
    local = VoxelGridSpec(
        local_grid_for_pose(pose, 0.0).origin, 0.08, (20, 18, 12), local_grid_for_pose(pose, 0.0).rotation
    )
    fast = sample_local_grid(occ, local)
    np.testing.assert_array_equal(fast, sample_local_grid_reference(occ, local))
    assert fast.dtype == np.uint8


def test_full_local_grid_shape_and_outside_is_ignored(occ):
    pose = pose_from_yaw_pitch([4.5, 2.0, 1.3], 0.0, 0.0)  # looking at the east wall, 0.5 m away
    labels = sample_local_grid(occ, local_grid_for_pose(pose, 0.0))
    assert labels.shape == (60, 60, 36)
    assert (labels[20:] == IGNORE).all()  # beyond the scene grid (more than 1.6 m ahead)
    assert (labels[:5] != IGNORE).any()


def test_sample_local_grid_rejects_other_voxel_size(occ):
    with pytest.raises(ValueError, match="voxel size"):
        sample_local_grid(occ, VoxelGridSpec(np.zeros(3), 0.1, (4, 4, 4)))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_frustum_mask_matches_reference(seed):
    rng = np.random.default_rng(seed)
    pose = _random_pose(rng)
    grid = _small_grid(rng, rotated=seed % 2 == 1, pose=pose)
    for max_depth in (None, 1.5):
        fast = frustum_mask(grid, INTR, pose, max_depth=max_depth)
        ref = frustum_mask_reference(grid, INTR, pose, max_depth=max_depth)
        np.testing.assert_array_equal(fast, ref)
        assert 0 < ref.sum() < ref.size  # the test sees part of the grid, not all of it


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_observed_mask_matches_reference(room, seed):
    rng = np.random.default_rng(seed)
    pose = _random_pose(rng)
    with SceneRenderer(room, RenderConfig(intrinsics=INTR)) as r:
        depth = r.render(pose, ("depth",)).depth
    grid = _small_grid(rng, rotated=seed % 2 == 0, pose=pose)
    fast = observed_mask(grid, depth, INTR, pose)
    ref = observed_mask_reference(grid, depth, INTR, pose)
    np.testing.assert_array_equal(fast, ref)
    assert ref.any()


def test_observed_voxels_end_at_the_surface(room, occ):
    pose = pose_from_yaw_pitch([2.5, 2.0, 1.3], 0.5, -0.2)
    with SceneRenderer(room) as r:
        out = r.render(pose, ("depth",))
        intr = r.intrinsics
    mask = observed_mask(occ.grid, out.depth, intr, pose)
    pts, _ = backproject_depth(out.depth, intr, pose)
    # Voxels between the camera and the hits are observed (away from the image border, where a
    # voxel holding a point in view can have its centre outside the view) ...
    interior = np.zeros((128, 128), dtype=bool)
    interior[16:-16, 16:-16] = True
    mid = 0.5 * (pts[interior[out.depth > 0]] + pose[:3, 3])
    mid_idx, mid_inside = occ.grid.world_to_index(mid)
    assert mask[tuple(mid_idx[mid_inside].T)].mean() > 0.99
    # ... and most voxels holding a hit (the rest have their centre over half a voxel behind it).
    # Hits on the floor / walls lie on voxel faces: the snap of the ray-cast rule (1 mm along +x,
    # +y, +z) puts them in the voxel on the face's positive side, whichever way float error fell.
    idx, inside = occ.grid.world_to_index(pts + 1e-3)
    assert mask[tuple(idx[inside].T)].mean() > 0.8
    # ... the camera's own voxel is observed, and the voxels well behind the hits are not.
    cam_idx, _ = occ.grid.world_to_index(pose[None, :3, 3])
    assert mask[tuple(cam_idx[0])]
    rays = pts - pose[:3, 3]
    behind = pts + 0.3 * rays / np.linalg.norm(rays, axis=1, keepdims=True)
    bidx, binside = occ.grid.world_to_index(behind)
    assert mask[tuple(bidx[binside].T)].mean() < 0.05
    assert mask.sum() < frustum_mask(occ.grid, intr, pose).sum()


def test_observed_mask_of_empty_depth_is_empty(occ):
    mask = observed_mask(occ.grid, np.zeros((24, 32), np.float32), INTR, np.eye(4))
    assert mask.shape == occ.grid.shape and not mask.any()


def test_observed_mask_rejects_mismatched_depth(occ):
    with pytest.raises(ValueError, match="depth shape"):
        observed_mask(occ.grid, np.zeros((10, 10), np.float32), INTR, np.eye(4))
