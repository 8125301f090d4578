from __future__ import annotations

import numpy as np
import pytest
import torch

from gpocc_env.core.grid import VoxelGridSpec
from perception.models import GPOccModel, preset
from perception.models.ablation import cut_to_ablation

SMALL = {"feature_dim": 16, "backbone_widths": (8, 16, 16, 16), "head_hidden": 16, "fusion_heads": 2}


def _model(name: str, seed: int = 0) -> GPOccModel:
    torch.manual_seed(seed)
    return GPOccModel(preset(name, **SMALL, prune_tau=0.0))


def _grid(pose: np.ndarray) -> VoxelGridSpec:
    return VoxelGridSpec(
        origin=pose[:3, 3] + np.array([0.0, -2.0, -1.25]), voxel_size=0.25, shape=(16, 16, 10)
    )


def test_the_gpocc_cut_keeps_the_weights_and_a_warm_started_gpocc_pp_begins_as_it(tiny_batch):
    source = _model("gpocc_pp", seed=1)
    cut = cut_to_ablation(source, "gpocc")
    assert cut.config.fusion == "none" and not cut.config.offsets and cut.fusion is None
    for key, weight in cut.state_dict().items():
        torch.testing.assert_close(weight, source.state_dict()[key], rtol=0, atol=0)
    again = _model("gpocc_pp", seed=2)
    assert again.warm_start(cut.state_dict()) == ["fusion", "offset_head"]
    images, K, c2w, _ = tiny_batch(b=1, t=2)
    grids = [[_grid(c2w[0, 0].numpy().astype(np.float64))] * 2]
    with torch.no_grad():
        want = cut(images, K, c2w, local_grids=grids).occupancy
        got = again.eval()(images, K, c2w, local_grids=grids).occupancy
        full = source.eval()(images, K, c2w, local_grids=grids).occupancy
    torch.testing.assert_close(got, want, atol=1e-6, rtol=1e-5)
    assert not torch.allclose(full, want)  # the source's fusion and offsets did change the result


def test_the_k1_cut_predicts_the_surface_anchor_of_each_ray(tiny_batch):
    source = _model("gpocc", seed=3)  # no fusion or offsets: the cut changes K alone
    cut = cut_to_ablation(source, "gpocc_no_ray_sampling")
    assert cut.config.num_anchors == 1
    images, K, c2w, _ = tiny_batch(b=1, t=1)
    with torch.no_grad():
        want = source.train()(images, K, c2w).gaussians_cam[0][0]  # train mode: anchor order (v, u, k)
        got = cut.train()(images, K, c2w).gaussians_cam[0][0]
    k = source.config.num_anchors
    assert got.means.shape[0] * k == want.means.shape[0]
    for field in ("means", "scales", "rotations", "opacities", "semantics"):
        torch.testing.assert_close(getattr(got, field), getattr(want, field)[::k], atol=1e-6, rtol=1e-5)


def test_cut_to_ablation_refuses_an_unknown_name():
    with pytest.raises(ValueError, match="unknown ablation 'k2'"):
        cut_to_ablation(_model("gpocc"), "k2")
