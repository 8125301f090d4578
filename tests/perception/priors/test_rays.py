from __future__ import annotations

import numpy as np
import torch

from gpocc_env.core.camera import CameraIntrinsics, pixel_rays
from perception.priors.rays import camera_rays, plucker_rays, scale_intrinsics


def test_camera_rays_match_the_numpy_convention_including_quarter_scaling():
    intr = CameraIntrinsics(fx=50.0, fy=40.0, cx=30.0, cy=22.0, width=64, height=48)
    K = torch.tensor(intr.matrix)
    for normalize in (True, False):
        ours = camera_rays(K, 48, 64, normalize=normalize).numpy()
        np.testing.assert_allclose(ours, pixel_rays(intr, normalize=normalize), atol=1e-12)
    quarter = camera_rays(scale_intrinsics(K, 0.25), 12, 16).numpy()
    np.testing.assert_allclose(quarter, pixel_rays(intr.scaled(0.25)), atol=1e-12)


def test_camera_rays_batch_dims():
    K = torch.tensor(CameraIntrinsics.from_hfov(90, 8, 8).matrix).expand(2, 3, 3, 3)
    assert camera_rays(K, 8, 8).shape == (2, 3, 8, 8, 3)


def test_plucker_moment_is_the_same_for_every_point_of_the_ray():
    gen = torch.Generator().manual_seed(1)
    rays = torch.nn.functional.normalize(torch.randn(4, 5, 3, generator=gen, dtype=torch.float64), dim=-1)
    pose = torch.eye(4, dtype=torch.float64)
    angle = 0.7
    pose[:3, :3] = torch.tensor(
        [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]],
        dtype=torch.float64,
    )
    pose[:3, 3] = torch.tensor([1.0, -2.0, 0.5], dtype=torch.float64)
    p = plucker_rays(rays, pose)
    r_w, m = p[..., :3], p[..., 3:]
    torch.testing.assert_close(r_w, rays @ pose[:3, :3].T)
    point = pose[:3, 3] + 2.5 * r_w  # another point of the same ray
    torch.testing.assert_close(torch.cross(point, r_w, dim=-1), m)
    torch.testing.assert_close((r_w * m).sum(-1), torch.zeros(4, 5, dtype=torch.float64))
