"""Sparse Gaussian-to-occupancy against hand-computed cases and the dense reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gpocc_env.core.grid import VoxelGridSpec
from perception.gaussians import Gaussians, normalize
from perception.splatting import SplatConfig, gaussians_to_occupancy, gaussians_to_occupancy_dense

DT = torch.float64
EXACT = SplatConfig(
    radius_sigmas=7.0
)  # cut-off at 7 sigma: dropped terms < e^-24.5, below float64 noise here


def yaw_rotation(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def small_grid(yaw: float = 0.3, shape=(10, 9, 8)) -> VoxelGridSpec:
    return VoxelGridSpec(np.array([0.1, -0.2, 0.05]), 0.08, shape, yaw_rotation(yaw))


def gaussians_in(grid: VoxelGridSpec, n: int, seed: int, dtype=DT, scale=(0.02, 0.1)) -> Gaussians:
    gen = torch.Generator().manual_seed(seed)
    local = torch.rand(n, 3, generator=gen, dtype=DT) * torch.tensor(grid.extent)
    means = local @ torch.tensor(grid.rotation).T + torch.tensor(grid.origin)
    lo, hi = scale
    return Gaussians(
        means=means.to(dtype),
        scales=(lo + (hi - lo) * torch.rand(n, 3, generator=gen, dtype=DT)).to(dtype),
        rotations=normalize(torch.randn(n, 4, generator=gen, dtype=DT)).to(dtype),
        opacities=torch.rand(n, generator=gen, dtype=DT).to(dtype),
        semantics=torch.randn(n, 11, generator=gen, dtype=DT).to(dtype),
    )


def leaves(g: Gaussians) -> list[torch.Tensor]:
    for t in (g.means, g.scales, g.rotations, g.opacities, g.semantics):
        t.requires_grad_(True)
    return [g.means, g.scales, g.rotations, g.opacities, g.semantics]


# --- hand-computed cases -------------------------------------------------------------------------
def isotropic(means, scale, opacity, logits) -> Gaussians:
    n = len(means)
    return Gaussians(
        torch.tensor(means, dtype=DT),
        torch.full((n, 3), scale, dtype=DT),
        torch.tensor([[1.0, 0, 0, 0]] * n, dtype=DT),
        torch.tensor(opacity, dtype=DT),
        torch.tensor(logits, dtype=DT),
    )


def test_one_gaussian_on_a_grid_matches_hand_computation():
    grid = VoxelGridSpec(np.zeros(3), 0.1, (5, 5, 5))
    logits = [[0.0] * 11]
    logits[0][4] = 2.0  # class 5 (chair)
    g = isotropic([[0.25, 0.25, 0.25]], 0.1, [0.5], logits)  # centre of voxel (2, 2, 2)
    out = gaussians_to_occupancy(g, grid, EXACT)
    eps = EXACT.eps
    # centre voxel: g = 1, clamped to 1 - eps
    torch.testing.assert_close(out[2, 2, 2, 0], torch.tensor(eps, dtype=DT))
    # face neighbour at one voxel = one sigma: g = exp(-1/2)
    k = math.exp(-0.5)
    torch.testing.assert_close(out[3, 2, 2, 0], torch.tensor(1 - k, dtype=DT))
    # corner neighbour at sqrt(3) sigma
    k3 = math.exp(-1.5)
    torch.testing.assert_close(out[1, 1, 1, 0], torch.tensor(1 - k3, dtype=DT))
    # semantics: p = a * voxel^3 / s^3 * g, sem = (p c + eps/11) / (p + eps)
    c = torch.softmax(torch.tensor(logits[0], dtype=DT), 0)
    p = 0.5 * 1.0 * k
    expected = (1 - (1 - k)) * (p * c + eps / 11) / (p + eps)
    torch.testing.assert_close(out[3, 2, 2, 1:], expected)
    assert out[..., 1:].sum(-1).argmax() == 2 * 25 + 2 * 5 + 2
    assert int(out[2, 2, 2].argmax()) == 5  # the centre voxel is a chair
    assert int(out[3, 2, 2, 1:].argmax()) + 1 == 5


def test_two_overlapping_gaussians_superpose_probabilistically():
    grid = VoxelGridSpec(np.zeros(3), 0.1, (4, 1, 1))
    la, lb = [0.0] * 11, [0.0] * 11
    la[2], lb[7] = 3.0, 3.0  # wall vs table
    # means at voxel centres x = 0.05 and 0.25; voxel 1 (x = 0.15) is one voxel from both
    g = isotropic([[0.05, 0.05, 0.05], [0.25, 0.05, 0.05]], [0.1, 0.2][0], [0.9, 0.3], [la, lb])
    g.scales[1] = 0.2
    out = gaussians_to_occupancy(g, grid, EXACT)
    ka, kb = math.exp(-0.5 * (0.1 / 0.1) ** 2), math.exp(-0.5 * (0.1 / 0.2) ** 2)
    occ = 1 - (1 - ka) * (1 - kb)
    torch.testing.assert_close(out[1, 0, 0, 0], torch.tensor(1 - occ, dtype=DT))
    pa, pb = 0.9 * (0.1 / 0.1) ** 3 * ka, 0.3 * (0.1 / 0.2) ** 3 * kb
    ca, cb = torch.softmax(torch.tensor(la, dtype=DT), 0), torch.softmax(torch.tensor(lb, dtype=DT), 0)
    sem = (pa * ca + pb * cb + EXACT.eps / 11) / (pa + pb + EXACT.eps)
    torch.testing.assert_close(out[1, 0, 0, 1:], occ * sem)


def test_opacity_geometry_option_scales_the_kernel():
    grid = VoxelGridSpec(np.zeros(3), 0.1, (3, 3, 3))
    g = isotropic([[0.15, 0.15, 0.15]], 0.1, [0.4], [[0.0] * 11])
    default = gaussians_to_occupancy(g, grid, EXACT)
    weighted = gaussians_to_occupancy(g, grid, SplatConfig(radius_sigmas=7.0, opacity_geometry=True))
    k = math.exp(-0.5)
    torch.testing.assert_close(default[2, 1, 1, 0], torch.tensor(1 - k, dtype=DT))
    torch.testing.assert_close(weighted[2, 1, 1, 0], torch.tensor(1 - 0.4 * k, dtype=DT))


def test_opacity_gate_is_a_soft_step_at_the_pruning_threshold():
    grid = VoxelGridSpec(np.zeros(3), 0.1, (3, 3, 3))
    k = math.exp(-0.5)
    gated = SplatConfig(radius_sigmas=7.0, opacity_gate=True, opacity_gate_slope=2.0)
    occ = {}
    for a in (0.001, 0.01, 0.1, 0.9):
        g = isotropic([[0.15, 0.15, 0.15]], 0.1, [a], [[0.0] * 11])
        occ[a] = float(1.0 - gaussians_to_occupancy(g, grid, gated)[2, 1, 1, 0])  # voxel one sigma away
    gate = lambda a: 1.0 / (1.0 + ((0.01 / 0.99) * (1.0 - a) / a) ** 2.0)  # noqa: E731
    for a, value in occ.items():
        assert value == pytest.approx(gate(a) * k, rel=1e-9)
    assert occ[0.01] == pytest.approx(0.5 * k) and occ[0.001] < 0.02 * k and occ[0.1] > 0.98 * k
    assert occ[0.9] == pytest.approx(k, rel=1e-3)  # above tau the geometry is the kernel's, as without
    with pytest.raises(ValueError, match="set one of them"):
        SplatConfig(opacity_gate=True, opacity_geometry=True)
    with pytest.raises(ValueError, match="opacity_gate_tau"):
        SplatConfig(opacity_gate=True, opacity_gate_tau=0.0)


def test_empty_voxels_are_empty_and_gaussians_outside_do_nothing():
    grid = small_grid()
    far = gaussians_in(grid, 5, seed=1)
    far.means = far.means + 100.0
    out = gaussians_to_occupancy(far, grid)
    torch.testing.assert_close(out[..., 0], torch.ones(grid.shape, dtype=DT))
    torch.testing.assert_close(out[..., 1:], torch.zeros(*grid.shape, 11, dtype=DT))
    empty = gaussians_to_occupancy(Gaussians.empty(dtype=DT), grid)
    torch.testing.assert_close(empty, out)
    # a set with nothing on the grid still back-propagates (zero gradients)
    ls = leaves(far)
    gaussians_to_occupancy(far, grid).sum().backward()
    assert all(t.grad is not None and not t.grad.any() for t in ls)


# --- sparse vs dense -----------------------------------------------------------------------------
@pytest.mark.parametrize("geometry", ["kernel", "opacity_geometry", "opacity_gate"])
def test_sparse_matches_dense_forward_and_backward(geometry: str):
    grid = small_grid()
    g = gaussians_in(grid, 25, seed=2)
    if geometry == "opacity_gate":  # opacities on both sides of the gate's tau
        g.opacities = torch.logspace(-4, -0.01, 25, dtype=DT)[
            torch.randperm(25, generator=torch.Generator().manual_seed(1))
        ]
    flags = {geometry: True} if geometry != "kernel" else {}
    cfg = SplatConfig(radius_sigmas=7.0, **flags)
    ls = leaves(g)
    sparse = gaussians_to_occupancy(g, grid, cfg)
    dense = gaussians_to_occupancy_dense(g, grid, cfg)
    torch.testing.assert_close(sparse, dense, rtol=0, atol=1e-12)
    weight = torch.randn(sparse.shape, generator=torch.Generator().manual_seed(0), dtype=DT)
    g_sparse = torch.autograd.grad((sparse * weight).sum(), ls)
    g_dense = torch.autograd.grad((dense * weight).sum(), ls)
    for name, a, b in zip(
        ["means", "scales", "rotations", "opacities", "semantics"], g_sparse, g_dense, strict=True
    ):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-9, msg=lambda m, name=name: f"grad {name}: {m}")


def test_sparse_at_three_sigma_differs_only_by_the_bounded_cut_off():
    grid = small_grid()
    g = gaussians_in(grid, 6, seed=3)
    cfg = SplatConfig(radius_sigmas=3.0)
    sparse = gaussians_to_occupancy(g, grid, cfg)
    dense = gaussians_to_occupancy_dense(g, grid, cfg)
    occ_s, occ_d = 1 - sparse[..., 0], 1 - dense[..., 0]
    # Dropped pairs lie beyond the m-sigma ellipsoid: each has g < exp(-m^2 / 2), and
    # |prod(1 - g) - prod(1 - g')| <= sum of the dropped g.
    bound = len(g) * math.exp(-0.5 * 3.0**2)
    assert float((occ_d - occ_s).max()) <= bound
    assert float((occ_s - occ_d).max()) <= 1e-12  # dropping terms can only lower occupancy
    assert float((occ_d - occ_s).max()) > 0  # and the cut-off is actually exercised


def test_float32_sparse_is_close_to_float64_dense():
    grid = small_grid(yaw=1.1)
    g64 = gaussians_in(grid, 40, seed=4)
    dense = gaussians_to_occupancy_dense(g64, grid, EXACT)
    sparse32 = gaussians_to_occupancy(g64.to(torch.float32), grid, EXACT)
    torch.testing.assert_close(sparse32.double(), dense, rtol=0, atol=2e-5)


def test_chunking_and_large_gaussian_path_do_not_change_the_result():
    grid = small_grid(shape=(12, 10, 9))
    g = gaussians_in(grid, 12, seed=5)
    g.scales[0] = torch.tensor([0.5, 0.3, 0.4], dtype=DT)  # stencil larger than the chunk: clipped slabs
    g.means[1] = g.means[1] - 0.6  # base voxel outside the grid, stencil overlapping it
    ref = gaussians_to_occupancy(g, grid, SplatConfig(radius_sigmas=4.0))
    tiny = gaussians_to_occupancy(g, grid, SplatConfig(radius_sigmas=4.0, max_pairs_per_chunk=100))
    torch.testing.assert_close(tiny, ref, rtol=0, atol=1e-12)
    dense = gaussians_to_occupancy_dense(g, grid, SplatConfig(radius_sigmas=4.0))
    torch.testing.assert_close(ref, dense, rtol=0, atol=len(g) * math.exp(-8.0))


def test_gradcheck_float64_tiny_sparse_and_dense():
    grid = VoxelGridSpec(np.array([0.0, 0.0, 0.0]), 0.1, (4, 3, 3), yaw_rotation(0.5))
    g = gaussians_in(grid, 3, seed=6, scale=(0.05, 0.12))
    inputs = tuple(leaves(g))

    # Project the 432 outputs on 3 random directions: the check still covers every input entry,
    # with 3 instead of 432 backward passes.
    proj = torch.randn(grid.num_voxels * 12, 3, generator=torch.Generator().manual_seed(1), dtype=DT)

    def fn(cfg, op):
        def f(means, scales, rotations, opacities, semantics):
            return op(Gaussians(means, scales, rotations, opacities, semantics), grid, cfg).reshape(-1) @ proj

        return f

    for og in (False, True):
        cfg = SplatConfig(radius_sigmas=3.0, opacity_geometry=og)
        assert torch.autograd.gradcheck(
            fn(cfg, gaussians_to_occupancy), inputs, eps=1e-6, atol=1e-6, fast_mode=True
        )
    assert torch.autograd.gradcheck(
        fn(EXACT, gaussians_to_occupancy_dense), inputs, eps=1e-6, atol=1e-6, fast_mode=True
    )


# --- invariance ------------------------------------------------------------------------------------
def test_moving_grid_and_gaussians_together_changes_nothing():
    grid = small_grid(yaw=0.2)
    g = gaussians_in(grid, 20, seed=7)
    before = gaussians_to_occupancy(g, grid, EXACT)
    c, s = math.cos(0.9), math.sin(0.9)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    c, s = math.cos(0.4), math.sin(0.4)
    Rx = np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = Rz @ Rx, [3.0, -1.5, 0.7]
    moved_grid = VoxelGridSpec(
        T[:3, :3] @ grid.origin + T[:3, 3], grid.voxel_size, grid.shape, T[:3, :3] @ grid.rotation
    )
    after = gaussians_to_occupancy(g.transform(torch.tensor(T)), moved_grid, EXACT)
    torch.testing.assert_close(after, before, rtol=0, atol=1e-10)


def test_bad_inputs_raise_clear_errors():
    grid = small_grid()
    with pytest.raises(TypeError, match="Gaussians"):
        gaussians_to_occupancy("not gaussians", grid)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="VoxelGridSpec"):
        gaussians_to_occupancy(Gaussians.empty(), (10, 10, 10))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="radius_sigmas"):
        SplatConfig(radius_sigmas=0)
    with pytest.raises(ValueError, match="unknown keys"):
        SplatConfig.from_dict({"radius": 3})
    assert SplatConfig.from_dict({"radius_sigmas": 5.0}).radius_sigmas == 5.0
