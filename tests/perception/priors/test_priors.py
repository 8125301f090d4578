from __future__ import annotations

import pytest
import torch

from gpocc_env.core.camera import CameraIntrinsics
from perception.priors import BuiltinPrior, SensorDepthPrior, downsample_depth_to_range
from perception.priors.sensor_depth import downsample_depth_to_range_reference


def _K(b: int, h: int, w: int) -> torch.Tensor:
    return torch.tensor(CameraIntrinsics.from_hfov(80.0, w, h).matrix, dtype=torch.float32).expand(b, 3, 3)


def test_builtin_prior_shapes_and_depth_bounds():
    torch.manual_seed(0)
    prior = BuiltinPrior((8, 16, 16, 24), 16, d_max=5.0)
    with torch.no_grad():
        out = prior(torch.rand(2, 3, 32, 48), _K(2, 32, 48))
    assert out.features.shape == (2, 8, 16, 24)
    assert out.features_quarter.shape == (2, 16, 8, 12)
    assert out.depth.shape == (2, 1, 8, 12) and out.depth_valid.all()
    assert float(out.depth.min()) > 0 and float(out.depth.max()) < 5.0
    assert sum(p.numel() for p in BuiltinPrior((24, 48, 96, 128), 64, 10.0).parameters()) < 3_000_000


def test_builtin_prior_rejects_bad_images():
    prior = BuiltinPrior((8, 16, 16, 24), 16, d_max=5.0)
    with pytest.raises(ValueError, match="multiples of 4"):
        prior(torch.rand(1, 3, 30, 32), _K(1, 30, 32))
    with pytest.raises(ValueError, match=r"\[B, 3, H, W\]"):
        prior(torch.rand(1, 4, 32, 32), _K(1, 32, 32))


@pytest.mark.parametrize("reduce", ["median", "min"])
def test_downsample_depth_to_range_matches_the_loop_reference(reduce):
    gen = torch.Generator().manual_seed(0)
    depth = 0.5 + 4 * torch.rand(2, 16, 24, generator=gen, dtype=torch.float64)
    depth[torch.rand(depth.shape, generator=gen) < 0.3] = 0.0  # holes
    depth[0, :4, :4] = 0.0  # a block with no valid pixel
    K = torch.tensor(CameraIntrinsics(20.0, 22.0, 11.0, 9.0, 24, 16).matrix).expand(2, 3, 3)
    rng, valid = downsample_depth_to_range(depth, K, 4, reduce)
    ref_rng, ref_valid = downsample_depth_to_range_reference(depth, K, 4, reduce)
    assert torch.equal(valid, ref_valid) and not bool(valid[0, 0, 0, 0])
    torch.testing.assert_close(rng, ref_rng, atol=1e-12, rtol=1e-12)


def test_constant_z_depth_becomes_range_along_the_quarter_rays():
    K = _K(1, 16, 16).double()
    rng, valid = downsample_depth_to_range(torch.full((1, 16, 16), 2.0, dtype=torch.float64), K)
    assert valid.all()
    centre = rng[0, 0, 1:3, 1:3]  # the four cells around the principal point
    assert float(rng.min()) == pytest.approx(float(centre.min()))
    assert float(rng.max()) > 2.0 and float(centre.min()) > 2.0 - 1e-12


def test_sensor_prior_uses_measured_depth_and_falls_back_to_prediction():
    torch.manual_seed(0)
    prior = SensorDepthPrior((8, 16, 16, 24), 16, d_max=5.0)
    depth = torch.full((1, 32, 32), 3.0)
    depth[:, :4, :4] = 0.0  # no return in the top-left block
    with torch.no_grad():
        out = prior(torch.rand(1, 3, 32, 32), _K(1, 32, 32), depth)
    assert not bool(out.depth_valid[0, 0, 0, 0]) and bool(out.depth_valid[0, 0, 1:, 1:].all())
    torch.testing.assert_close(out.depth[0, 0, 0, 0], out.predicted_depth[0, 0, 0, 0])
    assert float(out.depth[0, 0, 4, 4]) >= 3.0
    with pytest.raises(ValueError, match="needs depth"):
        prior(torch.rand(1, 3, 32, 32), _K(1, 32, 32))


def test_depth_anything_prior_from_a_tiny_random_checkpoint(tmp_path):
    transformers = pytest.importorskip("transformers")
    from perception.models import GPOccModel, preset

    backbone = transformers.Dinov2Config(
        image_size=56,
        patch_size=14,
        hidden_size=32,
        num_hidden_layers=4,
        num_attention_heads=2,
        intermediate_size=64,
        out_indices=[1, 2, 3, 4],
        reshape_hidden_states=False,
    )
    cfg = transformers.DepthAnythingConfig(
        backbone_config=backbone,
        reassemble_hidden_size=32,
        neck_hidden_sizes=[8, 16, 32, 32],
        fusion_hidden_size=16,
        head_hidden_size=8,
    )
    torch.manual_seed(0)
    transformers.DepthAnythingForDepthEstimation(cfg).save_pretrained(tmp_path / "tiny_da")
    config = preset(
        "gpocc", prior="depth_anything", depth_anything_path=str(tmp_path / "tiny_da"), feature_dim=16
    )
    model = GPOccModel(config).train()
    images = torch.rand(1, 1, 3, 32, 48)
    K = _K(1, 32, 48).unsqueeze(0)
    out = model(images, K, torch.eye(4).expand(1, 1, 4, 4))
    assert out.depth.shape == (1, 1, 8, 12)
    out.depth.mean().backward()  # gradients flow into the transformer backbone
    assert model.prior.model.backbone.embeddings.patch_embeddings.projection.weight.grad is not None
    with pytest.raises(FileNotFoundError, match=r"config\.json"):
        GPOccModel(config.replace(depth_anything_path=str(tmp_path / "missing")))
