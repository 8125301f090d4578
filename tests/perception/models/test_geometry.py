"""The depth-geometry features (perception/models/geometry.py) and their place in the model."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gpocc_env.core.camera import CameraIntrinsics, pose_from_yaw_pitch
from perception.models import GPOccModel, preset
from perception.models.geometry import DepthGeometryEncoder, geometry_inputs, geometry_inputs_reference
from perception.priors.rays import camera_rays

SMALL = {"feature_dim": 16, "backbone_widths": (8, 16, 16, 16), "head_hidden": 16, "fusion_heads": 2}
RGBD = {**SMALL, "prior": "sensor_depth"}


def _rays_and_pose(h: int, w: int, pitch: float, height: float = 1.4):
    K = torch.tensor(CameraIntrinsics.from_hfov(90.0, w, h).matrix, dtype=torch.float64)
    rays = camera_rays(K, h, w).unsqueeze(0)  # [1, h, w, 3]
    pose = pose_from_yaw_pitch(np.array([0.3, -0.2, height]), yaw=0.4, pitch=pitch)
    return rays, torch.tensor(pose, dtype=torch.float64).unsqueeze(0)


def test_inputs_equal_the_per_pixel_reference_forward_and_backward():
    gen = torch.Generator().manual_seed(3)
    rays, c2w = _rays_and_pose(5, 6, pitch=-0.3)
    rays = torch.cat([rays, rays])
    c2w = torch.cat([c2w, c2w]).clone()
    c2w[1, 2, 3] = 0.9  # a second, lower camera
    depth = (1.0 + 3.0 * torch.rand(2, 5, 6, generator=gen, dtype=torch.float64)).requires_grad_(True)
    fast = geometry_inputs(depth, rays, c2w)
    slow = geometry_inputs_reference(depth, rays, c2w)
    assert fast.shape == (2, 5, 5, 6)
    torch.testing.assert_close(fast, slow, atol=1e-10, rtol=1e-9)
    weights = torch.randn(fast.shape, generator=gen, dtype=torch.float64)
    (g_fast,) = torch.autograd.grad((fast * weights).sum(), depth)
    (g_slow,) = torch.autograd.grad((slow * weights).sum(), depth)
    torch.testing.assert_close(g_fast, g_slow, atol=1e-9, rtol=1e-8)


def _plane_depth(rays: torch.Tensor, c2w: torch.Tensor, normal: np.ndarray, offset: float) -> torch.Tensor:
    """Range along each ray to the world plane ``normal . x = offset``."""
    r_w = (c2w[:, None, None, :3, :3] @ rays.unsqueeze(-1)).squeeze(-1)
    n = torch.tensor(normal, dtype=rays.dtype)
    o = c2w[:, None, None, :3, 3]
    return (offset - (o * n).sum(-1)) / (r_w * n).sum(-1)


def test_a_floor_is_horizontal_at_height_zero_and_a_wall_is_vertical():
    rays, c2w = _rays_and_pose(8, 8, pitch=-1.2, height=1.4)  # looking steeply down at the floor
    maps = geometry_inputs(_plane_depth(rays, c2w, np.array([0.0, 0.0, 1.0]), 0.0), rays, c2w)[0]
    torch.testing.assert_close(maps[0], torch.zeros_like(maps[0]), atol=1e-9, rtol=0)  # world height
    torch.testing.assert_close(maps[1], torch.full_like(maps[1], -1.4), atol=1e-9, rtol=0)  # below the camera
    torch.testing.assert_close(
        maps[2], torch.ones_like(maps[2]), atol=1e-5, rtol=0
    )  # n_z = 1 (eps of the norm)
    assert float(maps[3].min()) > 0.0  # the normal faces the camera
    rays, c2w = _rays_and_pose(8, 8, pitch=0.0)
    normal = np.array([np.cos(0.4), np.sin(0.4), 0.0])  # a wall ahead (the camera's yaw is 0.4)
    maps = geometry_inputs(_plane_depth(rays, c2w, normal, 3.0), rays, c2w)[0]
    torch.testing.assert_close(maps[2], torch.zeros_like(maps[2]), atol=1e-5, rtol=0)
    r_w = (c2w[0, :3, :3] @ rays[0].unsqueeze(-1)).squeeze(-1)  # [h, w, 3] world
    incidence = (r_w * torch.tensor(normal)).sum(-1)  # cos of each ray's angle to the wall's normal
    torch.testing.assert_close(maps[3], incidence, atol=1e-5, rtol=0)


def test_the_encoder_starts_as_zero_and_learns():
    enc = DepthGeometryEncoder(channels=16, hidden=8)
    rays, c2w = _rays_and_pose(8, 8, pitch=-0.3)
    depth = torch.full((1, 8, 8), 2.0, dtype=torch.float64)
    enc = enc.double()
    out = enc(depth, rays, c2w)
    assert out.shape == (1, 16, 8, 8) and float(out.detach().abs().max()) == 0.0
    (out - 1.0).pow(2).sum().backward()
    assert float(enc.net[-1].weight.grad.abs().sum()) > 0  # the zeroed layer learns first
    assert float(enc.net[0].weight.grad.abs().sum()) == 0.0  # the layers before it wait for it


def _model(seed: int, **overrides) -> GPOccModel:
    torch.manual_seed(seed)
    return GPOccModel(preset("gpocc_pp", **{**RGBD, **overrides}))


def test_a_model_warm_started_without_it_predicts_what_the_source_predicts(tiny_batch):
    source = _model(1).eval()
    model = _model(2, geometry_features=True, geometry_hidden=8)
    assert model.warm_start(source.state_dict()) == ["geometry"]
    model.eval()
    images, K, c2w, depth = tiny_batch(b=1, t=2)
    with torch.no_grad():
        want, got = source(images, K, c2w, depth), model(images, K, c2w, depth)
        for a, b in zip(want.gaussians_world[0], got.gaussians_world[0], strict=True):
            torch.testing.assert_close(b.semantics, a.semantics, atol=1e-6, rtol=1e-5)
        # the module is wired in: once its last layer is not zero, the semantics move
        model.geometry.net[-1].weight.normal_(0.0, 0.1)
        moved = model(images, K, c2w, depth)
    assert not torch.allclose(moved.gaussians_world[0][1].semantics, want.gaussians_world[0][1].semantics)
    # and streaming still equals the whole sequence with it
    model.reset_stream()
    with torch.no_grad():
        steps = [
            model.stream_step(images[:, i : i + 1], K[:, :1], c2w[:, i : i + 1], depth[:, i : i + 1])
            for i in range(2)
        ]
    torch.testing.assert_close(
        steps[1].gaussians_world[0][0].semantics, moved.gaussians_world[0][1].semantics, atol=1e-5, rtol=1e-4
    )


def test_config_checks_and_a_richer_source_is_refused():
    with pytest.raises(ValueError, match="geometry_hidden"):
        preset("gpocc_pp", geometry_hidden=0)
    richer = _model(1, geometry_features=True, geometry_hidden=8).state_dict()
    with pytest.raises(ValueError, match="lacks"):
        _model(2).warm_start(richer)
    assert _model(1).num_parameters()["geometry"] == 0
    assert _model(1, geometry_features=True, geometry_hidden=8).num_parameters()["geometry"] > 0


def test_the_backbone_module_starts_exact_from_a_source_without_it_and_is_wired_in(tiny_batch):
    source = _model(1, geometry_features=True, geometry_hidden=8).eval()
    model = _model(2, geometry_features=True, geometry_hidden=8, geometry_backbone=True)
    assert model.warm_start(source.state_dict()) == ["backbone_geometry"]
    model.eval()
    images, K, c2w, depth = tiny_batch(b=1, t=2)
    depth = depth.clone()
    depth[:, :, :4, :4] = 0.0  # a block with no measurement: the module adds nothing there
    with torch.no_grad():
        want, got = source(images, K, c2w, depth), model(images, K, c2w, depth)
        torch.testing.assert_close(
            got.gaussians_world[0][1].semantics, want.gaussians_world[0][1].semantics, atol=1e-6, rtol=1e-5
        )
        model.backbone_geometry.net[-1].weight.normal_(0.0, 0.1)
        model.backbone_geometry.net[-1].bias.normal_(0.0, 0.1)
        moved = model(images, K, c2w, depth)
    assert not torch.allclose(moved.gaussians_world[0][1].semantics, want.gaussians_world[0][1].semantics)
    # the deeper stages see it: a gradient reaches its first layer through the prior's output
    out = model(images, K, c2w, depth)
    out.gaussians_world[0][0].semantics.sum().backward()
    assert float(model.backbone_geometry.net[0].weight.grad.abs().sum()) > 0
    assert model.num_parameters()["backbone_geometry"] > 0


def test_the_backbone_module_needs_the_sensor_prior():
    with pytest.raises(ValueError, match="geometry_backbone needs prior='sensor_depth'"):
        preset("gpocc_pp", **{**SMALL, "geometry_backbone": True})
