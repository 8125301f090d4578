"""The torch data sets: shapes, dtypes, and that the stored ground truth is the env's."""

from __future__ import annotations

import numpy as np
import torch

from gpocc_env.core.camera import CameraIntrinsics
from gpocc_env.core.grid import LOCAL_GRID_SHAPE, local_grid_for_pose
from gpocc_env.scenes import scene_for_split
from gpocc_env.voxels import frustum_mask, observed_mask, sample_local_grid, voxelize_scene
from perception.data import ClipDataset, FrameDataset, PriorFrameDataset, SequenceDataset, local_grids_of
from perception.data.sequence import unpack_mask


def test_frame_dataset_shapes(tiny_dataset):
    ds = FrameDataset(tiny_dataset.out_path)
    assert len(ds) == 2 * 4
    item = ds[5]
    s = tiny_dataset.image_size
    assert item["images"].shape == (1, 3, s, s) and item["images"].dtype == torch.float32
    assert float(item["images"].min()) >= 0.0 and float(item["images"].max()) <= 1.0
    assert item["depth"].shape == (1, s, s)
    assert item["intrinsics"].shape == (1, 3, 3) and item["cam_to_world"].shape == (1, 4, 4)
    assert item["local_labels"].shape == (1, *LOCAL_GRID_SHAPE) and item["local_labels"].dtype == torch.uint8
    assert item["frustum"].shape == (1, *LOCAL_GRID_SHAPE) and item["frustum"].dtype == torch.bool


def test_prior_frames_are_the_monocular_frames_in_the_same_order(tiny_dataset):
    frames, prior = FrameDataset(tiny_dataset.out_path), PriorFrameDataset(tiny_dataset.out_path)
    assert len(prior) == len(frames)
    for i in range(len(frames)):
        a, b = frames[i], prior[i]
        assert set(b) == {"images", "depth", "intrinsics", "cam_to_world"}
        for k in b:
            assert torch.equal(a[k], b[k]), (i, k)
    assert len(prior.index._cache) == tiny_dataset.num_scenes  # every sequence decoded once, then kept


def test_stored_ground_truth_matches_the_env(tiny_dataset):
    """Recompute frame 2 of sequence 1 from the env and compare every stored array."""
    item = FrameDataset(tiny_dataset.out_path)[4 + 2]
    scene = scene_for_split("train", 1)
    occ = voxelize_scene(scene)
    pose = item["cam_to_world"][0].double().numpy()
    intr = CameraIntrinsics.from_hfov(tiny_dataset.hfov_deg, tiny_dataset.image_size, tiny_dataset.image_size)
    np.testing.assert_allclose(item["intrinsics"][0].numpy(), intr.matrix, rtol=1e-6)
    grid = local_grids_of({k: v[None] for k, v in item.items()})[0][0]
    assert grid == local_grid_for_pose(pose, scene.floor_z)
    np.testing.assert_array_equal(item["local_labels"][0].numpy(), sample_local_grid(occ, grid))
    np.testing.assert_array_equal(item["frustum"][0].numpy(), frustum_mask(grid, intr, pose))
    seq = SequenceDataset(tiny_dataset.out_path)[1]
    np.testing.assert_array_equal(seq["scene_labels"], occ.labels)
    depth = seq["depth"][2].numpy()
    np.testing.assert_array_equal(seq["observed"][2], observed_mask(occ.grid, depth, intr, pose))
    assert seq["scene_index"] == 1 and seq["scene_grid"] == occ.grid


def test_frames_see_something(tiny_dataset):
    ds = FrameDataset(tiny_dataset.out_path)
    for i in range(len(ds)):
        item = ds[i]
        fr = item["frustum"][0]
        lab = item["local_labels"][0][fr]
        assert fr.float().mean() > 0.2  # the frustum covers a good part of the local grid
        assert ((lab > 0) & (lab < 12)).any()  # some occupied voxels in view
        assert (item["depth"] > 0).float().mean() > 0.5  # indoor: most pixels hit a surface


def test_clips_and_sequences(tiny_dataset):
    clips = ClipDataset(tiny_dataset.out_path, clip_length=3, stride=1)
    assert len(clips) == 2 * 2
    a, b = clips[0], FrameDataset(tiny_dataset.out_path)[1]
    torch.testing.assert_close(a["images"][1], b["images"][0])
    seq = SequenceDataset(tiny_dataset.out_path)[0]
    assert seq["images"].shape[0] == 4 and seq["observed"].shape == (4, *seq["scene_grid"].shape)
    assert seq["labels"].shape == (4, 32, 32)


def test_unpack_mask_roundtrip():
    rng = np.random.default_rng(0)
    m = rng.random((3, 5, 7, 2)) > 0.5
    bits = np.stack([np.packbits(x.reshape(-1)) for x in m])
    np.testing.assert_array_equal(unpack_mask(bits, (5, 7, 2)), m)
