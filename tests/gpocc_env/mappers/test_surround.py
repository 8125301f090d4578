"""The surround mappers: back-projection against the camera model's reference, priority, per-step memory."""

from __future__ import annotations

import numpy as np
import pytest

from gpocc_env.core.camera import CameraIntrinsics, backproject_depth, pose_from_yaw_pitch
from gpocc_env.core.classes import OutdoorClassId as C
from gpocc_env.mappers.protocol import Frame, Mapper
from gpocc_env.mappers.surround import DepthBackprojectionMapper, SurroundOracleMapper, labels_reference
from gpocc_env.scenes.streets import EgoGridConfig

INTR = CameraIntrinsics.from_hfov(70.0, 24, 12)
GRID = EgoGridConfig(shape=(40, 40, 16)).spec(0.0, 0.0, 0.4)


def _frame(seed: int, yaw: float) -> Frame:
    rng = np.random.default_rng(seed)
    depth = rng.uniform(2.0, 9.0, (12, 24)).astype(np.float32)
    depth[rng.random((12, 24)) < 0.2] = 0.0  # sky
    labels = rng.choice([int(C.CAR), int(C.DRIVEABLE_SURFACE), int(C.MANMADE), int(C.PEDESTRIAN)], (12, 24))
    pose = pose_from_yaw_pitch(np.array([0.3, -0.2, 1.55]), yaw, -0.2)
    return Frame(np.zeros((12, 24, 3), np.uint8), depth, INTR, pose, labels.astype(np.uint8), 0, 0)


def test_protocol_and_oracle_matches_reference():
    frames = [_frame(0, 0.4), _frame(1, 2.0)]
    oracle = SurroundOracleMapper()
    assert isinstance(oracle, Mapper)
    oracle.reset(GRID)
    oracle.update(frames)
    pts, cls = [], []
    for f in frames:
        p, valid = backproject_depth(f.depth, f.intrinsics, f.cam_to_world)
        pts.append(p)
        cls.append(f.labels[valid])
    ref = labels_reference(np.concatenate(pts), np.concatenate(cls), GRID)
    got = oracle.labels(GRID)
    assert np.array_equal(got, ref) and (got > 0).sum() > 50
    probs = oracle.occupancy(GRID)
    assert probs.shape == (*GRID.shape, 17) and np.allclose(probs.sum(-1), 1.0)
    seen = oracle.observed(GRID)
    assert seen[got > 0].all() and seen.sum() > (got > 0).sum()  # free space in front of the hits


def test_pedestrian_wins_a_shared_voxel_and_the_map_is_per_step():
    depth = np.full((12, 24), 5.0, np.float32)
    labels = np.full((12, 24), int(C.DRIVEABLE_SURFACE), np.uint8)
    labels[6, 12] = int(C.PEDESTRIAN)
    pose = pose_from_yaw_pitch(np.array([0.0, 0.0, 1.55]), 0.4)
    oracle = SurroundOracleMapper()
    oracle.reset(GRID)
    oracle.update([Frame(np.zeros((12, 24, 3), np.uint8), depth, INTR, pose, labels)])
    got = oracle.labels(GRID)
    assert (got == int(C.PEDESTRIAN)).sum() == 1
    oracle.update([Frame(np.zeros((12, 24, 3), np.uint8), np.zeros_like(depth), INTR, pose, labels)])
    assert not oracle.labels(GRID).any()  # only the latest step's frames count


def test_backprojection_baseline_classes_by_height():
    frames = [_frame(3, 1.0)]
    base = DepthBackprojectionMapper(ground_band_m=0.3)
    base.reset(GRID)
    base.update(frames)
    p, _ = backproject_depth(frames[0].depth, INTR, frames[0].cam_to_world)
    cls = np.where(p[:, 2] < 0.3, int(C.DRIVEABLE_SURFACE), int(C.MANMADE)).astype(np.uint8)
    assert np.array_equal(base.labels(GRID), labels_reference(p, cls, GRID))
    assert not base.needs_labels
    with pytest.raises(ValueError, match="label_source"):
        SurroundOracleMapper(label_source="image")  # the subclasses fix it


def test_memory_keeps_static_classes_and_drops_moving_ones():
    from gpocc_env.core.grid import VoxelGridSpec

    scene = VoxelGridSpec(np.array([-30.0, -30.0, -1.25]), 0.5, (120, 120, 14))
    region = EgoGridConfig(shape=(40, 40, 16)).spec(0.0, 0.0, 0.0)
    mapper = SurroundOracleMapper(memory=True)
    mapper.reset(scene)
    first = _frame(5, 0.3)
    mapper.update([first])
    seen = mapper.labels(region)
    second = _frame(6, 2.5)
    mapper.update([second])
    after = mapper.labels(region)
    static = np.isin(seen, [int(C.DRIVEABLE_SURFACE), int(C.MANMADE)])
    moving = np.isin(seen, [int(C.CAR), int(C.PEDESTRIAN)])
    assert static.any() and moving.any()
    assert (after[static] > 0).all()  # static voxels of step 1 are remembered
    now = SurroundOracleMapper()
    now.reset(scene)
    now.update([second])
    only_now = now.labels(region)
    # a moving class survives only where the latest step put one
    assert not np.any(np.isin(after, [4, 7]) & ~np.isin(only_now, [4, 7]))
    assert (after > 0).sum() > (only_now > 0).sum()
