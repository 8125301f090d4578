from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from gpocc_env.core.camera import CameraIntrinsics, pose_from_yaw_pitch
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.mappers.protocol import Mapper
from perception.checkpoints import save_checkpoint
from perception.mapping import GPOccMapper, GPOccMapperConfig
from perception.mapping.frustum import (
    frustum_observed_indices,
    frustum_observed_reference,
    in_free_space,
    in_free_space_reference,
)
from perception.models import GPOccModel, preset
from tests.perception.mapping.rig import SCENE, SMALL, make_frames, make_mapper
from tests.perception.splatting.test_splat import yaw_rotation

_frames = make_frames
_mapper = make_mapper


@pytest.mark.parametrize("grid_yaw", [0.0, 0.4])
def test_frustum_box_version_matches_the_all_voxels_reference(grid_yaw):
    grid = VoxelGridSpec(SCENE.origin, SCENE.voxel_size, SCENE.shape, yaw_rotation(grid_yaw))
    intr = CameraIntrinsics.from_hfov(80.0, 32, 24)
    pose = pose_from_yaw_pitch(np.array([0.3, 0.2, 1.1]), yaw=0.3, pitch=-0.3)
    rng = 0.5 + 2.0 * np.random.default_rng(0).random((6, 8))
    fast = np.zeros(grid.num_voxels, dtype=bool)
    fast[frustum_observed_indices(grid, intr, pose, rng, margin=0.08)] = True
    ref = frustum_observed_reference(grid, intr, pose, rng, margin=0.08)
    assert ref.sum() > 50
    np.testing.assert_array_equal(fast.reshape(grid.shape), ref)
    # with the voxels observed before skipped, only the new ones are returned
    before = np.zeros(grid.shape, dtype=bool)
    before[::2] = True
    new = frustum_observed_indices(grid, intr, pose, rng, margin=0.08, skip=before)
    expected = np.flatnonzero(ref & ~before)
    np.testing.assert_array_equal(np.sort(new), expected)


def test_mapper_streams_frames_into_the_memory(tmp_path):
    mapper = _mapper(tmp_path)
    assert isinstance(mapper, Mapper)
    with pytest.raises(RuntimeError, match="reset"):
        mapper.update(_frames(0))
    mapper.reset(SCENE)
    assert mapper.observed().sum() == 0
    np.testing.assert_allclose(mapper.occupancy()[..., 0], 1.0)  # nothing known: empty with probability 1
    sizes = []
    for step in range(3):
        mapper.update(_frames(step))
        sizes.append(len(mapper.memory))
    assert mapper.model.cached_steps == 3 and mapper.steps == 3  # window 8 keeps up to 7 past steps
    assert 0 < sizes[0] <= sizes[-1]
    occ = mapper.occupancy()
    assert occ.shape == (*SCENE.shape, 12) and occ.dtype == np.float32
    np.testing.assert_allclose(occ.sum(-1), 1.0, atol=1e-4)
    assert float((1 - occ[..., 0]).max()) > 0.1  # the Gaussians occupy something
    seen = mapper.observed()
    assert seen.shape == SCENE.shape and 0 < seen.sum() < SCENE.num_voxels
    region = SCENE.crop(np.array([4, 4, 2]), np.array([14, 12, 10]))
    assert mapper.occupancy(region).shape == (10, 8, 8, 12)
    np.testing.assert_array_equal(mapper.observed(region), seen[4:14, 4:12, 2:10])
    mapper.reset(SCENE)
    assert len(mapper.memory) == 0 and mapper.model.cached_steps == 0 and mapper.observed().sum() == 0
    mapper.close()


def test_mapper_resizes_frames_and_uses_sensor_depth(tmp_path):
    mapper = _mapper(tmp_path, "gpocc", prior="sensor_depth")
    mapper.config = GPOccMapperConfig(image_size=(32, 32))
    mapper.reset(SCENE)
    mapper.update(_frames(0, size=48, cameras=1))
    means_cam = mapper.memory.gaussians.means.numpy()
    pose = _frames(0, size=48, cameras=1)[0].cam_to_world
    z = (means_cam - pose[:3, 3]) @ pose[:3, :3][:, 2]
    assert float(z.min()) > 1.5 - 1e-3  # anchors start at the measured z-depth 1.5 and extend behind it


def test_mapper_runs_a_mono_depth_model_on_rgb_and_the_pose(tmp_path):
    mapper = _mapper(tmp_path, "gpocc", prior="mono_depth", mono_depth_widths=(8, 8, 16, 16, 16))
    mapper.reset(SCENE)
    frames = _frames(0, cameras=1)
    deep = [dataclasses.replace(f, depth=np.full_like(f.depth, 50.0)) for f in frames]
    mapper.update(frames)
    means = mapper.memory.gaussians.means.clone()
    assert len(means) > 0
    mapper.reset(SCENE)
    mapper.update(deep)  # its depth comes from the image: the sensor's does not move a Gaussian
    torch.testing.assert_close(mapper.memory.gaussians.means, means)


def test_factory_builds_the_gpocc_mapper(tmp_path):
    from gpocc_env.mappers.registry import make_mapper

    torch.manual_seed(0)
    path = save_checkpoint(tmp_path / "m.pt", GPOccModel(preset("gpocc", **SMALL)))
    mapper = make_mapper("gpocc", checkpoint=str(path), image_size=(32, 32))
    assert isinstance(mapper, GPOccMapper) and mapper.config.image_size == (32, 32)
    with pytest.raises(ValueError, match="unknown keys"):
        GPOccMapper.from_checkpoint(path, image_sise=(32, 32))


def test_the_checkpoints_calibrated_settings_are_the_mappers_defaults(tmp_path):
    torch.manual_seed(0)
    defaults = {"occupancy_threshold": 0.9, "free_space_carving": True}
    path = save_checkpoint(tmp_path / "m.pt", GPOccModel(preset("gpocc", **SMALL)), mapper_defaults=defaults)
    assert GPOccMapper.from_checkpoint(path).config == GPOccMapperConfig(**defaults)
    overridden = GPOccMapper.from_checkpoint(path, occupancy_threshold=None).config
    assert overridden.occupancy_threshold is None and overridden.free_space_carving  # one by one
    assert GPOccMapper.from_checkpoint(path, config=GPOccMapperConfig()).config == GPOccMapperConfig()


def test_free_space_test_matches_the_one_point_reference():
    intr = CameraIntrinsics.from_hfov(80.0, 32, 24)
    pose = pose_from_yaw_pitch(np.array([0.3, 0.2, 1.1]), yaw=0.3, pitch=-0.3)
    gen = np.random.default_rng(1)
    rng = 0.5 + 2.5 * gen.random((6, 8))
    # camera-frame points over (and a little beyond) the image, 0.1..3 m deep, some behind the camera
    u, v = gen.uniform(-4, 36, 400), gen.uniform(-4, 28, 400)
    z = gen.uniform(0.1, 3.0, 400) * np.where(gen.random(400) < 0.1, -1.0, 1.0)
    cam = np.stack([(u - intr.cx) / intr.fx * z, (v - intr.cy) / intr.fy * z, z], -1)
    points = cam @ pose[:3, :3].T + pose[:3, 3]
    fast = in_free_space(points, intr, pose, rng, margin=0.2)
    ref = in_free_space_reference(points, intr, pose, rng, margin=0.2)
    assert 20 < fast.sum() < len(points) - 20  # both outcomes occur
    np.testing.assert_array_equal(fast, ref)


def test_carving_removes_memory_gaussians_seen_as_free_space(tmp_path):
    """Flat measured depth 1.5 m (sensor-depth prior): a mean 0.8 m ahead is carved, one behind is kept."""
    from perception.gaussians import Gaussians

    mapper = _mapper(tmp_path, "gpocc", prior="sensor_depth", mapper_kwargs={"free_space_carving": True})
    mapper.reset(SCENE)
    frame = _frames(0, cameras=1)
    pose = frame[0].cam_to_world
    ahead = pose[:3, 3] + 0.8 * pose[:3, 2]  # on the optical axis, in front of the surface
    behind = pose[:3, 3] + 2.5 * pose[:3, 2]  # beyond the measured surface
    aside = pose[:3, 3] - 0.8 * pose[:3, 2]  # behind the camera: not seen
    means = torch.tensor(np.stack([ahead, behind, aside]), dtype=torch.float32)
    n = len(means)
    identity = torch.tensor([[1.0, 0.0, 0.0, 0.0]]).repeat(n, 1)
    mapper.memory.update(
        Gaussians(means, torch.full((n, 3), 0.03), identity, torch.ones(n), torch.zeros(n, 11))
    )
    before = {tuple(np.round(m, 4)) for m in mapper.memory.gaussians.means.numpy()}
    mapper.update(frame)
    after = {tuple(np.round(m, 4)) for m in mapper.memory.gaussians.means.numpy()}
    assert tuple(np.round(ahead.astype(np.float32), 4)) in before
    assert tuple(np.round(ahead.astype(np.float32), 4)) not in after
    assert {tuple(np.round(p.astype(np.float32), 4)) for p in (behind, aside)} <= after
    with pytest.raises(ValueError, match="carving_margin"):
        GPOccMapperConfig(carving_margin=-1.0)
    with pytest.raises(ValueError, match="occupancy_threshold"):
        GPOccMapperConfig.from_dict({"occupancy_threshold": 0.0})


def test_keyframes_integrate_only_the_steps_that_moved_the_rig_far_enough(tmp_path):
    """The rig moves 0.2 m per step: with a 0.3 m threshold steps 0, 2, 4 are integrated, and the map
    equals that of a mapper given only those steps."""
    mapper = _mapper(tmp_path, mapper_kwargs={"keyframe_translation": 0.3})
    only_keys = _mapper(tmp_path)
    mapper.reset(SCENE)
    only_keys.reset(SCENE)
    sizes = []
    for step in range(5):
        mapper.update(_frames(step))
        sizes.append(len(mapper.memory))
        if step % 2 == 0:
            only_keys.update(_frames(step))
    assert mapper.steps == 5 and mapper.keyframes == 3
    assert sizes[1] == sizes[0] and sizes[3] == sizes[2] and sizes[2] > sizes[1]  # skipped: unchanged
    np.testing.assert_array_equal(mapper.labels(), only_keys.labels())
    np.testing.assert_array_equal(mapper.observed(), only_keys.observed())
    mapper.reset(SCENE)  # the first step after a reset is always a keyframe
    mapper.update(_frames(3))
    assert mapper.keyframes == 1 and len(mapper.memory) > 0


def test_a_fixed_keyframe_schedule_integrates_every_kth_step_whatever_the_rig_did(tmp_path):
    """keyframe_every=2: steps 0, 2, 4 since reset, also when the rig stands still; a reset restarts it."""
    mapper = _mapper(tmp_path, mapper_kwargs={"keyframe_every": 2})
    only_keys = _mapper(tmp_path)
    mapper.reset(SCENE)
    only_keys.reset(SCENE)
    for step in range(5):
        mapper.update(_frames(0))  # the rig does not move: the motion rule would integrate step 0 only
        if step % 2 == 0:
            only_keys.update(_frames(0))
    assert (mapper.steps, mapper.keyframes) == (5, 3)
    np.testing.assert_array_equal(mapper.labels(), only_keys.labels())
    mapper.reset(SCENE)
    for step in range(3):
        mapper.update(_frames(step))
    assert mapper.keyframes == 2  # steps 0 and 2 of the new episode
    with pytest.raises(ValueError, match=r"keyframe_every=3 .*set keyframe_translation and"):
        GPOccMapperConfig(keyframe_every=3, keyframe_translation=0.3)
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="keyframe_every must be an int"):
            GPOccMapperConfig(keyframe_every=bad)


def test_keyframes_by_rotation_and_bad_thresholds(tmp_path):
    from gpocc_env.mappers.protocol import Frame

    mapper = _mapper(tmp_path, mapper_kwargs={"keyframe_rotation_deg": 45.0})
    mapper.reset(SCENE)
    base = _frames(0, cameras=1)[0]
    for i in range(4):  # turning 30 deg per step in place: steps 0 and 2 (60 deg) are keyframes
        pose = pose_from_yaw_pitch(base.cam_to_world[:3, 3], yaw=np.radians(30.0 * i), pitch=-0.2)
        mapper.update([Frame(base.rgb, base.depth, base.intrinsics, pose, camera_index=0, timestep=i)])
    assert mapper.keyframes == 2 and mapper.steps == 4
    for bad in (-0.1, float("inf"), True):
        with pytest.raises(ValueError, match="keyframe_rotation_deg"):
            GPOccMapperConfig(keyframe_rotation_deg=bad)
