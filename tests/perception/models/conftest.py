"""Small shared inputs for the model tests (tiny images keep the suite fast)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gpocc_env.core.camera import CameraIntrinsics, pose_from_yaw_pitch


@pytest.fixture
def tiny_batch():
    """A factory of seeded inputs: images [B, T, 3, H, W], intrinsics, poses walking forward."""

    def make(b: int = 1, t: int = 2, h: int = 32, w: int = 32, seed: int = 0, dtype=torch.float32):
        gen = torch.Generator().manual_seed(seed)
        images = torch.rand(b, t, 3, h, w, generator=gen, dtype=dtype)
        K = torch.tensor(CameraIntrinsics.from_hfov(90.0, w, h).matrix, dtype=dtype)
        intrinsics = K.expand(b, t, 3, 3).clone()
        poses = np.stack(
            [
                pose_from_yaw_pitch(np.array([0.1 * i, 0.05 * i, 1.3]), yaw=0.2 * i, pitch=-0.1)
                for i in range(t)
            ]
        )
        cam_to_world = torch.tensor(poses, dtype=dtype).expand(b, t, 4, 4).clone()
        depth = 1.0 + 3.0 * torch.rand(b, t, h, w, generator=gen, dtype=dtype)
        return images, intrinsics, cam_to_world, depth

    return make
