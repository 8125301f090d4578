"""The splats with the outdoor class set's 16 semantic logits: sparse against the dense reference."""

from __future__ import annotations

import pytest
import torch

from perception.gaussians import Gaussians
from perception.splatting import gaussians_to_occupancy
from perception.splatting.config import SplatConfig
from perception.splatting.dense import gaussians_to_occupancy_dense
from tests.perception.splatting.test_splat import DT, gaussians_in, leaves, small_grid


def _outdoor(n: int, seed: int) -> Gaussians:
    grid = small_grid()
    g = gaussians_in(grid, n, seed)
    gen = torch.Generator().manual_seed(seed + 1)
    return Gaussians(g.means, g.scales, g.rotations, g.opacities, torch.randn(n, 16, generator=gen, dtype=DT))


def test_sparse_matches_dense_with_16_semantic_classes_values_and_gradients():
    grid, cfg = small_grid(), SplatConfig(radius_sigmas=5.0)
    gs, gd = _outdoor(20, 3), _outdoor(20, 3)
    ls, ld = leaves(gs), leaves(gd)
    sparse, dense = gaussians_to_occupancy(gs, grid, cfg), gaussians_to_occupancy_dense(gd, grid, cfg)
    assert sparse.shape == (*grid.shape, 17)
    torch.testing.assert_close(sparse, dense, atol=1e-9, rtol=1e-7)
    torch.testing.assert_close(sparse.sum(-1), torch.ones(grid.shape, dtype=DT), atol=1e-12, rtol=0)
    proj = torch.randn(sparse.numel(), generator=torch.Generator().manual_seed(0), dtype=DT)
    (sparse.reshape(-1) @ proj).backward()
    (dense.reshape(-1) @ proj).backward()
    for a, b in zip(ls, ld, strict=True):
        torch.testing.assert_close(a.grad, b.grad, atol=1e-7, rtol=1e-5)


def test_a_semantic_width_of_no_class_set_is_rejected():
    g = _outdoor(4, 0)
    bad = Gaussians(g.means, g.scales, g.rotations, g.opacities, g.semantics[:, :13])
    with pytest.raises(ValueError, match="semantics"):
        gaussians_to_occupancy(bad, small_grid(), SplatConfig())
