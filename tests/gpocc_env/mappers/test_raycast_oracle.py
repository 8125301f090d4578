"""Ray casting of depth frames, the oracle mapper and the mapper factory."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from gpocc_env.core.camera import CameraIntrinsics, pose_from_yaw_pitch
from gpocc_env.core.grid import VoxelGridSpec, local_grid_for_pose
from gpocc_env.mappers import (
    Frame,
    Mapper,
    OracleMapper,
    RayCastConfig,
    cast_frame,
    make_mapper,
    occupancy_labels,
)

INTR = CameraIntrinsics.from_hfov(90.0, 32, 24)
GRID = VoxelGridSpec(origin=np.array([-1.0, -3.0, 0.0]), voxel_size=0.1, shape=(50, 60, 30))


def _wall_frame(distance: float = 2.0, label: int = 3) -> Frame:
    """A camera at (0, 0, 1.5) looking along +x at a wall x = distance: z-depth is ``distance`` everywhere."""
    pose = pose_from_yaw_pitch(np.array([0.0, 0.0, 1.5]), 0.0)
    depth = np.full((INTR.height, INTR.width), distance, dtype=np.float32)
    depth[0, 0] = 0.0  # one pixel without a hit
    labels = np.full(depth.shape, label, dtype=np.uint8)
    rgb = np.zeros((*depth.shape, 3), dtype=np.uint8)
    return Frame(rgb, depth, INTR, pose, labels)


def _reference_cast(frame: Frame, grid: VoxelGridSpec, cfg: RayCastConfig):
    """Slow per-pixel reference of cast_frame (hits: all pixels; free: strided pixels)."""
    hits, free = set(), set()
    R, t = frame.cam_to_world[:3, :3], frame.cam_to_world[:3, 3]
    step = cfg.free_step_m or grid.voxel_size
    margin = grid.voxel_size / 2 if cfg.free_margin_m is None else cfg.free_margin_m
    s = cfg.pixel_stride
    for v in range(INTR.height):
        for u in range(INTR.width):
            d = float(frame.depth[v, u])
            if d <= 0:
                continue
            ray = np.array([(u + 0.5 - INTR.cx) / INTR.fx, (v + 0.5 - INTR.cy) / INTR.fy, 1.0])
            unit = R @ (ray / np.linalg.norm(ray))
            rng = d * np.linalg.norm(ray)
            idx, inside = grid.world_to_index((t + unit * rng + cfg.hit_snap_m)[None])
            if inside[0]:
                hits.add(tuple(idx[0]))
            if v % s == s // 2 and u % s == s // 2:
                dist = np.arange(step / 2, rng - margin, step)
                dist = dist[dist < rng - margin]
                idx, inside = grid.world_to_index(t + unit * dist[:, None])
                free |= {tuple(int(x) for x in ijk) for ijk in idx[inside]}
    return hits, free


def _unflatten(flat, shape):
    return {tuple(int(x) for x in ijk) for ijk in np.stack(np.unravel_index(flat, shape), axis=-1)}


@pytest.mark.parametrize("stride", [1, 3])
def test_cast_frame_matches_reference(stride):
    frame = _wall_frame()
    cfg = RayCastConfig(pixel_stride=stride)
    fv = cast_frame(frame.depth, INTR, frame.cam_to_world, GRID, cfg)
    ref_hits, ref_free = _reference_cast(frame, GRID, cfg)
    assert _unflatten(fv.hit_index[fv.hit_index >= 0], GRID.shape) == ref_hits
    assert _unflatten(np.unique(fv.free_index), GRID.shape) == ref_free
    assert len(fv.hit_points) == INTR.width * INTR.height - 1
    # Hits lie on the wall.
    assert np.allclose(fv.hit_points[:, 0], 2.0, atol=1e-5)


def test_oracle_labels_hits_and_free_space():
    m = OracleMapper(pixel_stride=2)
    assert isinstance(m, Mapper)
    m.reset(GRID)
    m.update([_wall_frame(2.0, label=3)])
    labels, observed = m.labels(), m.observed()
    wall_i = round((2.0 - GRID.origin[0]) / GRID.voxel_size)  # the face x = 2 belongs to the voxel above it
    assert set(np.unique(labels[labels > 0])) == {3}
    assert np.all(np.argwhere(labels > 0)[:, 0] == wall_i)  # all hits in the wall's voxel layer
    assert observed[labels > 0].all()
    assert observed[:wall_i].any() and not observed[wall_i + 1 :].any()  # free space in front only
    probs = m.occupancy()
    assert probs.shape == (*GRID.shape, 12) and probs.dtype == np.float32
    assert np.allclose(probs.sum(-1), 1.0)
    assert np.array_equal(occupancy_labels(m), labels)


def test_oracle_keeps_occupied_voxels():
    m = OracleMapper()
    m.reset(GRID)
    m.update([_wall_frame(2.0, label=5)])
    before = m.labels().copy()
    m.update([_wall_frame(3.0, label=3)])  # a later frame sees through where the wall was
    assert np.all(m.labels()[before > 0] == 5)


def test_oracle_region_sampling_matches_reference():
    m = OracleMapper()
    m.reset(GRID)
    m.update([_wall_frame(1.5, label=8)])
    region = local_grid_for_pose(
        pose_from_yaw_pitch(np.array([0.2, 0.1, 1.5]), 0.3), floor_z=0.0, voxel_size=0.1, shape=(20, 10, 20)
    )
    got = m.labels(region)
    centers = region.centers().reshape(-1, 3)
    idx, inside = GRID.world_to_index(centers)
    ref = np.zeros(len(centers), dtype=np.uint8)
    ref[inside] = m.labels()[tuple(idx[inside].T)]
    assert np.array_equal(got.reshape(-1), ref) and got.any()


def test_oracle_needs_labels_and_reset():
    m = OracleMapper()
    with pytest.raises(RuntimeError, match="reset"):
        m.labels()
    m.reset(GRID)
    f = _wall_frame()
    with pytest.raises(ValueError, match="label image"):
        m.update([Frame(f.rgb, f.depth, f.intrinsics, f.cam_to_world, None)])


def test_make_mapper(monkeypatch):
    assert isinstance(make_mapper("oracle", pixel_stride=2), OracleMapper)
    assert make_mapper(None) is None
    m = OracleMapper()
    assert make_mapper(m) is m
    with pytest.raises(ValueError, match=r"unknown mapper 'occ'.*oracle"):
        make_mapper("occ")
    from perception.mapping.gpocc_mapper import GPOccMapper

    assert isinstance(make_mapper("gpocc"), GPOccMapper)  # no checkpoint given: the bundled one
    # The factory registered for "gpocc" (an entry point) is imported at the first make_mapper.
    monkeypatch.setitem(sys.modules, "perception.mapping.lazy", None)  # import now fails
    with pytest.raises(ImportError, match=r"make_mapper\('gpocc'\).*perception.mapping.lazy"):
        make_mapper("gpocc", checkpoint="x.pt")


def test_oracle_ground_truth_labels():
    gt = np.zeros(GRID.shape, dtype=np.uint8)
    gt[30] = 7  # the layer behind the face x = 2 ("sofa" there, whatever the label image says)
    m = OracleMapper(label_source="ground_truth")
    assert not m.needs_labels
    m.reset(GRID)
    with pytest.raises(RuntimeError, match="attach_ground_truth"):
        m.update([_wall_frame(2.0)])
    m.attach_ground_truth(GRID, gt)
    f = _wall_frame(2.0, label=3)
    m.update([Frame(f.rgb, f.depth, f.intrinsics, f.cam_to_world, None)])
    labels = m.labels()
    assert set(np.unique(labels)) == {0, 7} and np.all(np.argwhere(labels)[:, 0] == 30)
    image = OracleMapper()
    image.reset(GRID)
    image.update([f])
    assert np.array_equal(image.labels() > 0, labels > 0) and np.array_equal(image.observed(), m.observed())
