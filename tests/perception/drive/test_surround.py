"""GPOcc++ on the surround rig: the six views as one batch, 17 classes, streaming, the fusion uses."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gpocc_env.core.classes import NUM_SEMANTIC_CLASSES, OUTDOOR_NUM_CLASSES
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.scenes.streets.ground_truth import EgoGridConfig
from perception.drive.surround import merged_gaussians, splat_ego, stream_clip, surround_outputs
from perception.gaussians.gaussians import SEMANTIC_WIDTHS
from perception.losses import LossConfig, total_loss
from tests.perception.drive.conftest import TINY_SIZE, tiny_model

V = 6


def _step(seed: int, b: int = 1) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A random step of the rig: images [B, 6, 3, H, W], intrinsics, poses yawed round the car."""
    gen = torch.Generator().manual_seed(seed)
    w, h = TINY_SIZE
    images = torch.rand(b, V, 3, h, w, generator=gen)
    k = torch.tensor([[40.0, 0, w / 2], [0, 40.0, h / 2], [0, 0, 1]]).expand(b, V, 3, 3).clone()
    c2w = torch.zeros(b, V, 4, 4)
    for v in range(V):
        yaw = v * np.pi / 3
        fwd = torch.tensor([np.cos(yaw), np.sin(yaw), 0.0])
        right = torch.tensor([np.sin(yaw), -np.cos(yaw), 0.0])
        down = torch.tensor([0.0, 0.0, -1.0])
        c2w[:, v, :3, :3] = torch.stack([right, down, fwd], 1).float()
        c2w[:, v, :3, 3] = torch.tensor([0.1 * seed, 0.0, 1.6])
        c2w[:, v, 3, 3] = 1.0
    return images, k, c2w


def _grid() -> VoxelGridSpec:
    return EgoGridConfig(shape=(20, 20, 16)).spec(0.0, 0.0, 0.0)


def test_the_outdoor_model_predicts_17_classes_from_a_surround_batch():
    model = tiny_model()
    assert model.config.num_classes == OUTDOOR_NUM_CLASSES == 17
    with torch.no_grad():
        out = surround_outputs(model, *_step(0))
    assert len(out.gaussians_world) == 1 and len(out.gaussians_world[0]) == V
    g = merged_gaussians(out)[0]
    h, w = TINY_SIZE[1] // 4, TINY_SIZE[0] // 4
    assert g.semantics.shape == (V * h * w * model.config.num_anchors, 16)
    with torch.no_grad():
        probs = splat_ego(model, [g], [_grid()])
    assert probs.shape == (1, 20, 20, 16, 17)
    torch.testing.assert_close(probs.sum(-1), torch.ones(1, 20, 20, 16), atol=1e-5, rtol=0)
    assert float(probs[..., 0].min()) < 1.0  # some Gaussians reach the ego grid


def test_semantic_widths_are_those_of_the_class_sets():
    assert SEMANTIC_WIDTHS == (NUM_SEMANTIC_CLASSES, OUTDOOR_NUM_CLASSES - 1)


def test_streaming_two_steps_matches_the_whole_clip_with_step_ids():
    model = tiny_model()
    steps = [_step(0), _step(1)]
    model.reset_stream()
    with torch.no_grad():
        surround_outputs(model, *steps[0])
        assert model.cached_steps == 1
        streamed = surround_outputs(model, *steps[1])
        # reference: both steps in one forward, the six views of a step sharing its step id
        whole = model(
            *(torch.cat([a, b], 1) for a, b in zip(*steps, strict=True)),
            step_ids=torch.tensor([0] * V + [1] * V),
        )
    for v in range(V):
        a, b = streamed.gaussians_world[0][v], whole.gaussians_world[0][V + v]
        torch.testing.assert_close(a.means, b.means, atol=1e-4, rtol=1e-4)
        torch.testing.assert_close(a.semantics, b.semantics, atol=1e-4, rtol=1e-4)
    # the second step saw the first: without the cache its output differs
    model.reset_stream()
    with torch.no_grad():
        alone = surround_outputs(model, *steps[1], fusion="multiview")
    assert not torch.allclose(
        alone.gaussians_world[0][0].means, streamed.gaussians_world[0][0].means, atol=1e-4
    )


def test_per_view_fusion_is_each_view_alone():
    model = tiny_model()
    images, k, c2w = _step(2)
    with torch.no_grad():
        per_view = surround_outputs(model, images, k, c2w, fusion="per_view")
        full = surround_outputs(model, images, k, c2w, fusion="multiview")
        for v in (0, 3):  # reference: the view through the model on its own
            model.reset_stream()
            ref = model.stream_step(images[:, v : v + 1], k[:, v : v + 1], c2w[:, v : v + 1])
            torch.testing.assert_close(
                per_view.gaussians_world[0][v].means, ref.gaussians_world[0][0].means, atol=1e-4, rtol=1e-4
            )
    assert not torch.allclose(
        per_view.gaussians_world[0][0].means, full.gaussians_world[0][0].means, atol=1e-4
    )


def test_a_clip_trains_with_the_17_class_objective():
    model = tiny_model().train()
    steps = [_step(0), _step(1)]
    batch = {
        "images": torch.stack([s[0] for s in steps], 1),
        "intrinsics": torch.stack([s[1] for s in steps], 1),
        "cam_to_world": torch.stack([s[2] for s in steps], 1),
    }
    probs, _ = stream_clip(model, batch, [_grid()])
    target = torch.randint(0, 17, (1, 20, 20, 16), generator=torch.Generator().manual_seed(0))
    loss, terms = total_loss(probs.clamp_min(1e-6), target, None, LossConfig(class_weights=(1.0,) * 17))
    loss.backward()
    assert torch.isfinite(loss) and set(terms) >= {"focal", "lovasz", "geo_scal", "sem_scal"}
    assert model.gaussian_head.mlp.out.weight.grad.abs().sum() > 0
    assert model.cached_steps == 0  # the clip leaves no stream behind
    with pytest.raises(ValueError, match="class_weights"):
        total_loss(probs.detach(), target, None, LossConfig(class_weights=(1.0,) * 12))
