"""Property tests on random inputs: no NaN, probabilities in [0, 1], rows sum to 1, finite gradients."""

from __future__ import annotations

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from gpocc_env.core.grid import VoxelGridSpec
from perception.gaussians import Gaussians, normalize
from perception.memory import GaussianMemory, MemoryConfig
from perception.splatting import SplatConfig, gaussians_to_occupancy


def random_case(seed: int, n: int, scale_lo: float, scale_hi: float, opacity_geometry: bool):
    gen = torch.Generator().manual_seed(seed)
    yaw = float(torch.rand(1, generator=gen)) * 6.28
    c, s = np.cos(yaw), np.sin(yaw)
    grid = VoxelGridSpec(
        np.array([0.3, -0.1, 0.0]), 0.08, (7, 6, 5), np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    )
    local = (torch.rand(n, 3, generator=gen) * 1.4 - 0.2) * torch.tensor(grid.extent, dtype=torch.float32)
    means = local @ torch.tensor(grid.rotation, dtype=torch.float32).T + torch.tensor(
        grid.origin, dtype=torch.float32
    )
    g = Gaussians(
        means,
        scale_lo + (scale_hi - scale_lo) * torch.rand(n, 3, generator=gen),
        normalize(torch.randn(n, 4, generator=gen)),
        torch.rand(n, generator=gen),
        5.0 * torch.randn(n, 11, generator=gen),
    )
    return g, grid, SplatConfig(opacity_geometry=opacity_geometry)


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(0, 40),
    scale_lo=st.floats(0.001, 0.05),
    spread=st.floats(0.0, 0.3),
    opacity_geometry=st.booleans(),
)
def test_splat_outputs_are_distributions_with_finite_gradients(seed, n, scale_lo, spread, opacity_geometry):
    g, grid, cfg = random_case(seed, n, scale_lo, scale_lo + spread, opacity_geometry)
    for t in (g.means, g.scales, g.rotations, g.opacities, g.semantics):
        t.requires_grad_(True)
    out = gaussians_to_occupancy(g, grid, cfg)
    assert out.shape == (*grid.shape, 12)
    assert torch.isfinite(out).all()
    assert float(out.detach().min()) >= 0.0 and float(out.detach().max()) <= 1.0 + 1e-6
    torch.testing.assert_close(out.sum(-1), torch.ones(grid.shape), rtol=0, atol=1e-5)
    weight = torch.randn(out.shape, generator=torch.Generator().manual_seed(seed))
    (out * weight).sum().backward()
    for t in (g.means, g.scales, g.rotations, g.opacities, g.semantics):
        assert t.grad is not None and torch.isfinite(t.grad).all()


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 10_000), frames=st.integers(1, 4), mode=st.sampled_from(["paper", "bounded"]))
def test_memory_occupancy_stays_a_distribution(seed, frames, mode):
    mem = GaussianMemory(MemoryConfig(mode=mode, cell_budget=2))
    for f in range(frames):
        g, grid, cfg = random_case(seed + f, 60, 0.01, 0.06, False)
        g.means = g.means * 0.3 + 0.2  # crowd them so that fusion and budgets happen
        mem.update(g)
    out = mem.occupancy(grid, cfg)
    assert torch.isfinite(out).all()
    torch.testing.assert_close(out.sum(-1), torch.ones(grid.shape), rtol=0, atol=1e-5)
    g = mem.gaussians
    assert torch.isfinite(g.means).all() and (g.scales > 0).all()
    torch.testing.assert_close(g.rotations.norm(dim=-1), torch.ones(len(g)), rtol=0, atol=1e-5)
