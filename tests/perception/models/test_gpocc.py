from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gpocc_env.core.grid import VoxelGridSpec
from perception.gaussians import quat_to_rotmat
from perception.models import GPOccModel, preset
from perception.priors.rays import camera_rays, scale_intrinsics

SMALL = {"feature_dim": 16, "backbone_widths": (8, 16, 16, 16), "head_hidden": 16, "fusion_heads": 2}


def _model(name: str, seed: int = 0, **overrides) -> GPOccModel:
    torch.manual_seed(seed)
    return GPOccModel(preset(name, **{**SMALL, **overrides}))


def _small_grid(pose: np.ndarray) -> VoxelGridSpec:
    """A 16 x 16 x 10 grid of 0.25 m ahead of the camera (a cheap stand-in for the local grid)."""
    origin = pose[:3, 3] + np.array([0.0, -2.0, -1.25])
    return VoxelGridSpec(origin=origin, voxel_size=0.25, shape=(16, 16, 10))


@pytest.mark.parametrize("name", ["gpocc", "gpocc_fusion", "gpocc_pp", "gpocc_no_ray_sampling"])
def test_shapes_and_frames(tiny_batch, name):
    model = _model(name).train()  # no pruning: every anchor is a Gaussian
    images, K, c2w, _ = tiny_batch(b=2, t=2)
    out = model(images, K, c2w)
    k = model.config.num_anchors
    n = 8 * 8 * k
    assert out.depth.shape == (2, 2, 8, 8)
    assert out.anchors_cam.shape == (2, 2, n, 3)
    assert (out.offsets_cam is not None) == model.config.offsets
    assert out.occupancy is None
    for b in range(2):
        for t in range(2):
            gc, gw = out.gaussians_cam[b][t].validate(), out.gaussians_world[b][t].validate()
            assert len(gc) == n
            assert float(gc.scales.detach().min()) >= 0.01 and float(gc.scales.detach().max()) <= 0.08
            torch.testing.assert_close(gc.rotations.norm(dim=-1), torch.ones(n))
            assert float(gc.opacities.detach().min()) > 0 and float(gc.opacities.detach().max()) < 1
            expected = gc.transform(c2w[b, t])  # world = pose applied to the camera-frame Gaussians
            torch.testing.assert_close(gw.means, expected.means, atol=1e-5, rtol=1e-5)
            torch.testing.assert_close(
                quat_to_rotmat(gw.rotations), quat_to_rotmat(expected.rotations), atol=1e-5, rtol=0
            )


def test_ray_anchors_lie_on_the_camera_ray_at_the_predicted_range(tiny_batch):
    model = _model("gpocc").train()
    images, K, c2w, _ = tiny_batch(b=1, t=1)
    out = model(images, K, c2w)
    anchors = out.anchors_cam.reshape(1, 1, 8, 8, 16, 3)
    rays = camera_rays(scale_intrinsics(K, 0.25), 8, 8)  # [1, 1, 8, 8, 3]
    ranges = anchors.norm(dim=-1)  # [1, 1, 8, 8, 16]
    torch.testing.assert_close(
        anchors / ranges.unsqueeze(-1), rays.unsqueeze(-2).expand_as(anchors), atol=1e-5, rtol=0
    )
    torch.testing.assert_close(ranges[..., 0], out.depth)  # the first anchor is the surface point d * r
    steps = torch.diff(ranges, dim=-1)
    assert float(steps.detach().min()) > 0  # then evenly spaced behind it: linspace(0, 1, K) * scale
    torch.testing.assert_close(steps, steps[..., :1].expand_as(steps), atol=1e-5, rtol=1e-4)
    assert float((ranges[..., -1] - ranges[..., 0]).detach().max()) <= model.config.ray_extent_max + 1e-5
    # Without offsets the Gaussians sit exactly on the anchors.
    torch.testing.assert_close(out.gaussians_cam[0][0].means, out.anchors_cam[0, 0])


def test_no_ray_sampling_keeps_only_the_surface_point(tiny_batch):
    out = _model("gpocc_no_ray_sampling").train()(*tiny_batch(b=1, t=1)[:3])
    assert out.anchors_cam.shape == (1, 1, 64, 3)
    torch.testing.assert_close(out.anchors_cam.norm(dim=-1).reshape(1, 1, 8, 8), out.depth)


def test_offsets_are_bounded_and_move_the_centres(tiny_batch):
    model = _model("gpocc_pp", max_offset=0.05).train()
    out = model(*tiny_batch(b=1, t=2)[:3])
    assert float(out.offsets_cam.detach().abs().max()) <= 0.05
    assert float(out.offsets_cam.detach().abs().max()) > 0
    torch.testing.assert_close(out.gaussians_cam[0][1].means, out.anchors_cam[0, 1] + out.offsets_cam[0, 1])


def test_gradients_reach_every_head(tiny_batch):
    model = _model("gpocc_pp").train()
    images, K, c2w, _ = tiny_batch(b=1, t=2)
    pose = c2w[0, 0].numpy().astype(np.float64)
    grids = [[_small_grid(pose), _small_grid(pose)]]
    out = model(images, K, c2w, local_grids=grids)
    assert out.occupancy.shape == (1, 2, 16, 16, 10, 12)
    target = torch.randint(0, 12, out.occupancy.shape[:-1], generator=torch.Generator().manual_seed(0))
    loss = (
        -torch.log(out.occupancy.gather(-1, target.unsqueeze(-1)).clamp_min(1e-6)).mean() + out.depth.mean()
    )
    loss.backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None or not bool(p.grad.abs().sum() > 0)]
    assert missing == []


def test_streaming_equals_whole_sequence_for_gpocc_pp(tiny_batch):
    model = _model("gpocc_pp", cache_window=3).eval()
    images, K, c2w, _ = tiny_batch(b=1, t=5)
    with torch.no_grad():
        whole = model(images, K, c2w)
        model.reset_stream()
        steps = [
            model.stream_step(images[:, i : i + 1], K[:, i : i + 1], c2w[:, i : i + 1]) for i in range(5)
        ]
    assert model.cached_steps == 2
    for i, step in enumerate(steps):
        a, b = step.gaussians_world[0][0], whole.gaussians_world[0][i]
        assert len(a) == len(b)  # same pruning decisions
        torch.testing.assert_close(a.means, b.means, atol=1e-4, rtol=1e-4)
        torch.testing.assert_close(a.semantics, b.semantics, atol=1e-4, rtol=1e-4)
        torch.testing.assert_close(a.opacities, b.opacities, atol=1e-5, rtol=1e-4)
    model.reset_stream()
    assert model.cached_steps == 0


def test_a_stream_window_is_the_model_built_with_that_cache_window(tiny_batch):
    """``stream_step(window=w)`` on a model of window 8 gives the model of ``cache_window=w`` (same weights)."""
    wide, narrow = _model("gpocc_pp", cache_window=8).eval(), _model("gpocc_pp", cache_window=2).eval()
    images, K, c2w, _ = tiny_batch(b=1, t=4)

    def stream(model: GPOccModel, window: int | None) -> list[torch.Tensor]:  # the means of every step
        model.reset_stream()
        with torch.no_grad():
            steps = [
                model.stream_step(images[:, i : i + 1], K[:, i : i + 1], c2w[:, i : i + 1], window=window)
                for i in range(4)
            ]
        return [s.gaussians_world[0][0].means for s in steps]

    windowed = stream(wide, 2)
    assert wide.cached_steps == 1
    for a, b in zip(windowed, stream(narrow, None), strict=True):
        torch.testing.assert_close(a, b)
    full = stream(wide, None)
    assert not torch.allclose(windowed[3], full[3])  # a window of 8 sees more than a window of 2
    with pytest.raises(ValueError, match="window"):
        wide.stream_step(images[:, :1], K[:, :1], c2w[:, :1], window=0)


def test_determinism_same_seed_same_output(tiny_batch):
    inputs = tiny_batch(b=1, t=2)[:3]
    with torch.no_grad():
        a = _model("gpocc_pp", seed=3).eval()(*inputs)
        b = _model("gpocc_pp", seed=3).eval()(*inputs)
        c = _model("gpocc_pp", seed=4).eval()(*inputs)
    torch.testing.assert_close(a.gaussians_world[0][1].means, b.gaussians_world[0][1].means, rtol=0, atol=0)
    assert not torch.allclose(a.depth, c.depth)


def test_inference_prunes_low_opacity_gaussians(tiny_batch):
    model = _model("gpocc", prune_tau=0.505).eval()  # opacities start near 0.5
    with torch.no_grad():
        out = model(*tiny_batch(b=1, t=1)[:3])
        model.train()
        full = model(*tiny_batch(b=1, t=1)[:3])
    kept = full.gaussians_cam[0][0].opacities >= 0.505
    assert 0 < len(out.gaussians_cam[0][0]) == int(kept.sum()) < 1024
    torch.testing.assert_close(out.gaussians_cam[0][0].means, full.gaussians_cam[0][0].means[kept])


def test_sensor_depth_prior_places_the_surface_at_the_measured_z(tiny_batch):
    model = _model("gpocc", prior="sensor_depth").train()
    images, K, c2w, _ = tiny_batch(b=1, t=1)
    depth = torch.full((1, 1, 32, 32), 2.0)
    out = model(images, K, c2w, depth=depth)
    surface = out.anchors_cam.reshape(1, 1, 8, 8, 16, 3)[..., 0, :]
    torch.testing.assert_close(surface[..., 2], torch.full((1, 1, 8, 8), 2.0))  # z-depth 2 on every ray
    assert not torch.allclose(out.predicted_depth, out.depth)
    with pytest.raises(ValueError, match="sensor_depth prior needs depth"):
        model(images, K, c2w)


def test_bad_inputs_are_rejected(tiny_batch):
    model = _model("gpocc")
    images, K, c2w, _ = tiny_batch(b=1, t=2)
    with pytest.raises(ValueError, match="intrinsics"):
        model(images, K[:, :1], c2w)
    with pytest.raises(ValueError, match="multiples of 4"):
        model(images[..., :30, :30], K, c2w)
    with pytest.raises(ValueError, match="local_grids"):
        model(images, K, c2w, local_grids=[[None]])


def test_parameter_counts_are_reported_and_small():
    counts = {name: GPOccModel(preset(name)).num_parameters() for name in ("gpocc", "gpocc_pp")}
    print("parameter counts:", counts)  # reported in the test log (-s)
    assert counts["gpocc"]["fusion"] == 0 and counts["gpocc"]["offset_head"] == 0
    assert counts["gpocc_pp"]["fusion"] > 0 and counts["gpocc_pp"]["offset_head"] > 0
    assert counts["gpocc_pp"]["total"] < 3_000_000
    assert math.isclose(
        sum(v for k, v in counts["gpocc_pp"].items() if k != "total"), counts["gpocc_pp"]["total"]
    )


def test_multiview_stream_step_equals_forward_on_the_rig(tiny_batch):
    model = _model("gpocc_pp", fusion="multiview").eval()
    images, K, c2w, _ = tiny_batch(b=1, t=3)
    with torch.no_grad():
        whole = model(images, K, c2w)
        step = model.stream_step(images, K, c2w)
        again = model.stream_step(images, K, c2w)  # multi-view steps are independent: no cache
    for v in range(3):
        torch.testing.assert_close(step.gaussians_world[0][v].means, whole.gaussians_world[0][v].means)
        torch.testing.assert_close(again.gaussians_world[0][v].means, whole.gaussians_world[0][v].means)
    assert model.cached_steps == 0


def test_a_few_optimisation_steps_fit_one_frame(tiny_batch):
    from perception.losses import LossConfig, total_loss

    model = _model("gpocc_pp", num_anchors=4).train()  # few Gaussians keep the splatting backward cheap
    images, K, c2w, depth = tiny_batch(b=1, t=1)
    grid = _small_grid(c2w[0, 0].numpy().astype(np.float64))
    target = torch.zeros(1, 1, *grid.shape, dtype=torch.long)
    target[..., 6:10, 5:11, 3:7] = 5  # a "chair" block ahead of the camera
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(12):
        out = model(images, K, c2w, depth=depth, local_grids=[[grid]])
        loss, _ = total_loss(out.occupancy, target, None, LossConfig(), out.predicted_depth, depth, K)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.8 * losses[0], losses


def test_gpocc_pp_warm_started_from_gpocc_predicts_what_gpocc_predicts(tiny_batch):
    source = _model("gpocc", seed=1).eval()
    model = _model("gpocc_pp", seed=2)
    assert model.warm_start(source.state_dict()) == ["fusion", "offset_head"]
    model.eval()
    images, K, c2w, _ = tiny_batch(b=1, t=3)
    pose = c2w[0, 0].numpy().astype(np.float64)
    grids = [[_small_grid(pose)] * 3]
    with torch.no_grad():
        want, got = source(images, K, c2w, local_grids=grids), model(images, K, c2w, local_grids=grids)
    assert float(got.offsets_cam.abs().max()) == 0.0
    torch.testing.assert_close(got.occupancy, want.occupancy, atol=1e-6, rtol=1e-5)
    # a cold gpocc_pp from the same weights would not: its fusion changes the features from step 0
    cold = _model("gpocc_pp", seed=2)
    cold.load_state_dict({**cold.state_dict(), **source.state_dict()})
    with torch.no_grad():
        assert not torch.allclose(cold.eval()(images, K, c2w, local_grids=grids).occupancy, want.occupancy)


def test_warm_started_modules_still_learn(tiny_batch):
    model = _model("gpocc_pp", seed=2)
    model.warm_start(_model("gpocc", seed=1).state_dict())
    images, K, c2w, _ = tiny_batch(b=1, t=2)
    pose = c2w[0, 0].numpy().astype(np.float64)
    out = model.train()(images, K, c2w, local_grids=[[_small_grid(pose)] * 2])
    target = torch.randint(0, 12, out.occupancy.shape[:-1], generator=torch.Generator().manual_seed(0))
    loss = -torch.log(out.occupancy.gather(-1, target.unsqueeze(-1)).clamp_min(1e-6)).mean()
    loss.backward()
    for layer in (model.fusion.global_blocks[0].attn.proj, model.fusion.local_blocks[-1].mlp[-1]):
        assert float(layer.weight.grad.abs().sum()) > 0  # the zeroed output layers get gradients
    assert float(model.offset_head.mlp.out.weight.grad.abs().sum()) > 0


def test_warm_start_refuses_a_richer_or_mismatched_source():
    same = _model("gpocc_pp", seed=1)
    assert _model("gpocc_pp", seed=2).warm_start(same.state_dict()) == []
    with pytest.raises(ValueError, match="lacks"):
        _model("gpocc").warm_start(same.state_dict())
    partial = {k: v for k, v in _model("gpocc", seed=1).state_dict().items() if not k.startswith("sampler.")}
    with pytest.raises(ValueError, match="sampler"):
        _model("gpocc_pp").warm_start(partial)
    fusion_in_part = _model("gpocc_fusion", seed=1).state_dict()
    del fusion_in_part["fusion.cam_mlp.0.weight"]
    with pytest.raises(ValueError, match="cam_mlp"):
        _model("gpocc_pp").warm_start(fusion_in_part)
    with pytest.raises(ValueError, match="shape"):
        _model("gpocc_pp", num_anchors=4).warm_start(_model("gpocc", num_anchors=8).state_dict())
