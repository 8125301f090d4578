from __future__ import annotations

import numpy as np
import pytest
import torch

from gpocc_env.core.camera import CameraIntrinsics, pose_from_yaw_pitch
from gpocc_env.mappers.protocol import Mapper
from perception.checkpoints import save_checkpoint
from perception.mapping import GPOccMapper, GPOccMapperConfig
from perception.mapping.frustum import frustum_observed_indices, frustum_observed_reference
from perception.models import GPOccModel, preset
from tests.perception.mapping.rig import SCENE, SMALL, make_frames, make_mapper

_frames = make_frames
_mapper = make_mapper


def test_frustum_box_version_matches_the_all_voxels_reference():
    intr = CameraIntrinsics.from_hfov(80.0, 32, 24)
    pose = pose_from_yaw_pitch(np.array([0.3, 0.2, 1.1]), yaw=0.3, pitch=-0.3)
    rng = 0.5 + 2.0 * np.random.default_rng(0).random((6, 8))
    fast = np.zeros(SCENE.num_voxels, dtype=bool)
    fast[frustum_observed_indices(SCENE, intr, pose, rng, margin=0.08)] = True
    ref = frustum_observed_reference(SCENE, intr, pose, rng, margin=0.08)
    assert ref.sum() > 50
    np.testing.assert_array_equal(fast.reshape(SCENE.shape), ref)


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


def test_factory_builds_the_gpocc_mapper(tmp_path):
    from gpocc_env.mappers.factory import make_mapper

    torch.manual_seed(0)
    path = save_checkpoint(tmp_path / "m.pt", GPOccModel(preset("gpocc", **SMALL)))
    mapper = make_mapper("gpocc", checkpoint=str(path), image_size=(32, 32))
    assert isinstance(mapper, GPOccMapper) and mapper.config.image_size == (32, 32)
    with pytest.raises(ValueError, match="unknown keys"):
        GPOccMapper.from_checkpoint(path, image_sise=(32, 32))
