"""The "mono_depth" prior: its inputs against a loop, detached depth, shapes, checks, warm start."""

from __future__ import annotations

import math

import pytest
import torch

from gpocc_env.core.camera import CameraIntrinsics
from perception.models import GPOccModel, preset
from perception.priors import MonoDepthNet, MonoDepthPrior
from perception.priors.mono_depth import MONO_DEPTH_INPUTS, mono_depth_inputs
from tests.perception.tiny_model import TINY_MODEL

TINY_DEPTH = (8, 8, 16, 16, 16)


def _K(b: int, h: int, w: int, hfov: float = 80.0) -> torch.Tensor:
    return torch.tensor(CameraIntrinsics.from_hfov(hfov, w, h).matrix, dtype=torch.float32).expand(b, 3, 3)


def _pitched(b: int, pitch_deg: float) -> torch.Tensor:  # [B, 4, 4] OpenCV camera, looking along +x, z up
    base = torch.tensor([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # cam x, y, z -> world
    a = math.radians(-pitch_deg)  # the tilt about the camera x axis; pitch > 0 looks up
    tilt = torch.tensor([[1.0, 0.0, 0.0], [0.0, math.cos(a), math.sin(a)], [0.0, -math.sin(a), math.cos(a)]])
    c2w = torch.eye(4).repeat(b, 1, 1)
    c2w[:, :3, :3] = base @ tilt
    c2w[:, :3, 3] = torch.tensor([1.0, 2.0, 1.5])
    return c2w


def test_inputs_match_a_per_pixel_loop():
    gen = torch.Generator().manual_seed(0)
    images = torch.rand(2, 3, 8, 12, generator=gen)
    k = torch.stack([_K(1, 8, 12, 70.0)[0], _K(1, 8, 12, 100.0)[0]])
    c2w = torch.cat([_pitched(1, -20.0), _pitched(1, 10.0)])
    assert (c2w[:, 2, 3] == 1.5).all()
    x = mono_depth_inputs(images, k, c2w, d_max=6.0)
    assert x.shape == (2, MONO_DEPTH_INPUTS, 8, 12)
    for i in range(2):
        for v in range(8):
            for u in range(12):
                r = torch.tensor(
                    [(u + 0.5 - k[i, 0, 2]) / k[i, 0, 0], (v + 0.5 - k[i, 1, 2]) / k[i, 1, 1], 1.0]
                )
                r = r / r.norm()
                torch.testing.assert_close(x[i, :3, v, u], images[i, :, v, u])
                torch.testing.assert_close(x[i, 3:6, v, u], r, rtol=1e-6, atol=1e-6)
                up = (c2w[i, :3, :3] @ r)[2]
                torch.testing.assert_close(x[i, 6, v, u], up, rtol=1e-6, atol=1e-6)
                torch.testing.assert_close(x[i, 7, v, u], torch.tensor(1.5 / 1.5))
                # how far, horizontally, the ray meets the floor z = 0 from 1.5 m up, as a fraction of d_max
                horizontal = math.sqrt(1.0 - float(up) ** 2)
                floor = min(1.5 * horizontal / float(-up), 6.0) / 6.0 if float(up) < -1e-3 else 1.0
                assert float(x[i, 8, v, u]) == pytest.approx(floor, rel=1e-5)


def test_the_world_up_channel_reads_the_pitch_and_not_the_yaw():
    images, k = torch.rand(1, 3, 8, 8), _K(1, 8, 8)
    level, down = _pitched(1, 0.0), _pitched(1, -20.0)
    yawed = level.clone()
    c, s = math.cos(0.7), math.sin(0.7)
    yawed[:, :3, :3] = torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ level[0, :3, :3]
    up_level, up_down, up_yawed = (mono_depth_inputs(images, k, p, 6.0)[0, 6] for p in (level, down, yawed))
    torch.testing.assert_close(up_yawed, up_level, rtol=0, atol=1e-6)
    # a camera pitched down sees every ray further below the horizon
    assert bool((up_down < up_level).all())
    # a level camera's centre rows look at the horizon (up ~ 0), the top row up, the bottom row down
    assert float(up_level[0].mean()) > 0.2 and float(up_level[-1].mean()) < -0.2


def test_the_network_gives_a_bounded_quarter_resolution_range():
    torch.manual_seed(0)
    net = MonoDepthNet(TINY_DEPTH, d_max=6.0)
    with torch.no_grad():
        d = net(torch.randn(2, MONO_DEPTH_INPUTS, 64, 96))
    assert d.shape == (2, 1, 16, 24)
    assert float(d.min()) > 0 and float(d.max()) < 6.0
    with pytest.raises(ValueError, match="5 stage widths"):
        MonoDepthNet((8, 8, 16, 16), d_max=6.0)
    with torch.no_grad():  # decoded one stage further: half the stride
        assert MonoDepthNet(TINY_DEPTH, 6.0, out_stage=0)(
            torch.randn(1, MONO_DEPTH_INPUTS, 32, 48)
        ).shape == (
            1,
            1,
            16,
            24,
        )


def test_at_half_resolution_the_prior_keeps_the_quarter_grid_and_sees_the_pooled_inputs():
    torch.manual_seed(0)
    prior = MonoDepthPrior((8, 8, 16, 16), 16, 6.0, TINY_DEPTH, downsample=2).eval()
    images, k, c2w = torch.rand(2, 3, 64, 96), _K(2, 64, 96), _pitched(2, -10.0)
    with torch.no_grad():
        d = prior.predict_range(images, k, c2w)
        x = torch.nn.functional.avg_pool2d(mono_depth_inputs(prior.normalize_images(images), k, c2w, 6.0), 2)
        rho = prior.depth_net(x)
    assert d.shape == (2, 1, 16, 24) and rho.shape == d.shape
    assert bool((d >= rho - 1e-6).all())  # range >= horizontal distance
    with pytest.raises(ValueError, match="downsample must be 1 or 2"):
        MonoDepthPrior((8, 8, 16, 16), 16, 6.0, TINY_DEPTH, downsample=4)


def test_the_prior_detaches_the_depth_it_hands_to_the_heads():
    torch.manual_seed(0)
    prior = MonoDepthPrior((8, 8, 16, 16), 16, 6.0, TINY_DEPTH)
    out = prior(torch.rand(2, 3, 64, 64), _K(2, 64, 64), cam_to_world=_pitched(2, -10.0))
    assert out.features_quarter.shape == (2, 16, 16, 16) and out.depth.shape == (2, 1, 16, 16)
    assert out.depth_valid.all()
    assert not out.depth.requires_grad and out.predicted_depth.requires_grad
    torch.testing.assert_close(out.depth, out.predicted_depth.detach())
    out.predicted_depth.mean().backward()
    assert all(p.grad is None for p in prior.backbone.parameters())
    assert all(p.grad is not None for p in prior.depth_net.parameters())


def test_the_range_is_the_horizontal_distance_over_the_ray_s_horizontal_part():
    torch.manual_seed(0)
    prior = MonoDepthPrior((8, 8, 16, 16), 16, 6.0, TINY_DEPTH).eval()
    images, k, c2w = torch.rand(1, 3, 32, 32), _K(1, 32, 32), _pitched(1, -30.0)
    with torch.no_grad():
        rho = prior.depth_net(mono_depth_inputs(prior.normalize_images(images), k, c2w, 6.0))[0, 0]
        d = prior.predict_range(images, k, c2w)[0, 0]
    k4 = k[0].clone()
    k4[:2] /= 4
    for v, u in [(0, 0), (3, 5), (7, 7)]:
        r = torch.tensor([(u + 0.5 - k4[0, 2]) / k4[0, 0], (v + 0.5 - k4[1, 2]) / k4[1, 1], 1.0])
        up = float((c2w[0, :3, :3] @ (r / r.norm()))[2])
        expected = min(float(rho[v, u]) / max(math.sqrt(1 - up * up), 0.1), 6.0)
        assert float(d[v, u]) == pytest.approx(expected, rel=1e-5)


def test_the_prior_asks_for_the_pose():
    prior = MonoDepthPrior((8, 8, 16, 16), 16, 6.0, TINY_DEPTH)
    with pytest.raises(ValueError, match="needs cam_to_world"):
        prior(torch.rand(1, 3, 32, 32), _K(1, 32, 32))
    with pytest.raises(ValueError, match="needs cam_to_world"):
        prior(torch.rand(1, 3, 32, 32), _K(1, 32, 32), cam_to_world=torch.eye(4).repeat(2, 1, 1))


def test_model_with_the_prior_runs_and_the_occupancy_loss_does_not_reach_the_depth_net():
    torch.manual_seed(0)
    model = GPOccModel(preset("gpocc", prior="mono_depth", mono_depth_widths=TINY_DEPTH, **TINY_MODEL))
    out = model(torch.rand(1, 1, 3, 32, 32), _K(1, 32, 32)[None], _pitched(1, -10.0)[None], depth=None)
    g = out.gaussians_world[0][0]
    (g.means.sum() + g.opacities.sum() + g.semantics.sum()).backward()
    assert all(p.grad is None for p in model.prior.depth_net.parameters())
    assert any(p.grad is not None for p in model.gaussian_head.parameters())
    assert out.predicted_depth.requires_grad


def test_warm_start_from_a_sensor_depth_model_leaves_the_depth_net_fresh():
    torch.manual_seed(0)
    source = GPOccModel(preset("gpocc", prior="sensor_depth", **TINY_MODEL))
    target = GPOccModel(preset("gpocc", prior="mono_depth", mono_depth_widths=TINY_DEPTH, **TINY_MODEL))
    initial = {k: v.clone() for k, v in target.state_dict().items() if k.startswith("prior.depth_net.")}
    assert target.warm_start(source.state_dict()) == ["prior.depth_net"]
    state = target.state_dict()
    for k, v in source.state_dict().items():
        assert torch.equal(state[k], v), k
    assert all(torch.equal(state[k], v) for k, v in initial.items())
    partial = {**source.state_dict(), **dict(list(initial.items())[:2])}
    with pytest.raises(ValueError, match=r"only part of prior\.depth_net"):
        target.warm_start(partial)


def test_config_checks_the_depth_widths():
    with pytest.raises(ValueError, match="mono_depth_widths must be 5 positive ints"):
        preset("gpocc", prior="mono_depth", mono_depth_widths=(8, 8, 16, 16))
    assert preset("gpocc", prior="mono_depth").mono_depth_widths == (32, 48, 96, 128, 192)
    with pytest.raises(ValueError, match="mono_depth_downsample must be 1 or 2"):
        preset("gpocc", prior="mono_depth", mono_depth_downsample=3)
