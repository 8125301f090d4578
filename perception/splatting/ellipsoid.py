"""Forward-only Gaussian-to-occupancy with the m-sigma *ellipsoid* cut-off (the mapper's fast splat).

The differentiable sparse splat (:mod:`perception.splatting.splat`) lets each Gaussian touch the
voxel cube of radius ``ceil(m max(s) / voxel)``: every pair it drops lies beyond ``m`` sigma. The
same guarantee holds for the pairs *inside* the cube that lie beyond ``m`` sigma too, and for the
GPOcc++ Gaussians (scales close to one voxel, flat) they are most of the cube: at ``m = 3`` the
ellipsoid ``q <= m^2`` holds ~41 voxel centres where the cube holds 343 (measured on the shipped
model's frames). This op keeps exactly the pairs with ``q <= m^2``:

1. Per Gaussian and grid axis the ellipsoid's extent ``m sigma_a`` (``sigma_a^2 = Sigma_aa`` in voxel
   units) bounds the offsets ``|o_a| <= floor(m sigma_a + 0.5)`` around the voxel holding the mean;
   Gaussians are grouped by the largest of the three (a cube stencil each).
2. Per group the quadratic form of every stencil pair is one matrix product (as in the sparse
   splat); pairs with ``q > m^2`` or outside the grid are dropped before any exponential or scatter.
3. The 13 channels ``(log(1 - alpha g), p, p c)`` of the kept pairs are added, in float64, into a
   caller's running ``[V, 13]`` field with a sign (+1 adds Gaussians, -1 removes them).

Against the dense reference (no cut-off) a dropped pair has ``g < exp(-m^2 / 2)`` (``e^-4.5`` =
0.011 at ``m = 3``), the bound the cube cut-off states too; against the cube splat the two differ
only by pairs with that bound. The values of a pair depend only on the Gaussian's parameters and
the grid (computed in float64 whatever the batch), so subtracting a Gaussian removes what adding it
put in, up to float64 rounding (the running field of :class:`perception.mapping.field.OccupancyField`
relies on it). No gradients.
"""

from __future__ import annotations

import torch
from torch import Tensor

from gpocc_env.core.grid import VoxelGridSpec
from perception.gaussians.gaussians import Gaussians
from perception.splatting.config import SplatConfig
from perception.splatting.fields import NUM_FIELD_CHANNELS, TorchGrid, check_inputs, mixture_weights
from perception.splatting.splat import Stencil, _features, _quadratic_features

_CHUNK_PAIRS = 1 << 20  # box pairs (before the ellipsoid test) held at once


_STENCILS: dict[tuple[int, tuple[int, int, int], str], Stencil] = {}


def _cube(r: int, shape: tuple[int, int, int], device: torch.device) -> Stencil:
    """The float64 cube stencil of radius ``r`` on a grid of ``shape`` (built once, then reused)."""
    key = (r, shape, str(device))
    if key not in _STENCILS:
        if len(_STENCILS) > 64:  # many grids in one process (tests): keep the cache small
            _STENCILS.clear()
        offs = torch.arange(-r, r + 1, device=device)
        _STENCILS[key] = Stencil.box(offs, offs, offs, shape, torch.float64)
    return _STENCILS[key]


def _axis_sigmas(g: Gaussians, tg: TorchGrid) -> Tensor:  # -> [N, 3] std dev along the grid axes, voxels
    Rl = tg.rotation.T @ g.rotation_matrices()  # Gaussian axes in the grid frame
    return ((Rl * (g.scales / tg.voxel_size).unsqueeze(-2)).square().sum(-1)).sqrt()


@torch.no_grad()
def accumulate_ellipsoid_fields(
    g: Gaussians,  # world frame
    grid: VoxelGridSpec,
    config: SplatConfig,
    out: Tensor,  # [V, 13] float64 running sums (L, W, S) on grid, C-order voxels; updated in place
    sign: float = 1.0,
    touched: Tensor | None = None,  # [V] bool; set True at every voxel a kept pair reaches
) -> int:
    """Add ``sign`` times the ellipsoid-cut field sums of ``g`` into ``out``; returns the pair count."""
    if len(g) == 0:
        return 0
    check_inputs(g, grid, config)
    shape = grid.shape
    X, Y, Z = shape
    # float64 throughout: a pair's value must not depend on which other Gaussians share its batch
    # (float32 matrix products round differently by batch size), so that subtracting cancels adding
    g = Gaussians(*(t.double() for t in g.tensors()))
    tg = TorchGrid.from_spec(grid, g.device, torch.float64)
    u, A = _quadratic_features(g, tg)
    m = float(config.radius_sigmas)
    # the ellipsoid's extent along each grid axis bounds its box; one cube stencil per largest extent
    # (few groups: the q test below drops the rest of the cube, so a finer grouping buys nothing)
    reach = torch.floor(m * _axis_sigmas(g, tg) + 0.5).long().clamp_min(0)  # [N, 3]
    base = torch.floor(u).long()
    dims = torch.tensor(shape, device=u.device)
    lo, hi = base - reach, base + reach
    touches = ((hi >= 0) & (lo < dims)).all(-1)
    interior = ((lo >= 0) & (hi < dims)).all(-1)
    key = reach.amax(-1) * 2 + (~interior).long()
    kept = torch.nonzero(touches).squeeze(-1)
    if kept.numel() == 0:
        return 0
    key_sorted, perm = torch.sort(key[kept], stable=True)
    order = kept[perm]
    base, u, A = base[order], u[order], A[order]
    feat_h = _features(u, A, base) * -0.5  # coefficients of -q / 2
    w, alpha, c = mixture_weights(g[order], grid.voxel_size, config)
    coef = torch.cat([w.unsqueeze(-1), w.unsqueeze(-1) * c], dim=-1)  # [K, 12] (W, S)
    alpha = alpha if config.opacity_geometry else None
    lin_base = (base[:, 0] * Y + base[:, 1]) * Z + base[:, 2]
    min_exponent = -0.5 * m * m
    num_pairs = 0
    keys, counts = torch.unique_consecutive(key_sorted, return_counts=True)
    start = 0
    for k, n in zip(keys.tolist(), counts.tolist(), strict=True):
        boundary = k % 2 == 1
        stencil = _cube(k // 2, shape, u.device)
        step = max(1, _CHUNK_PAIRS // stencil.size)
        for s in range(start, start + n, step):
            e = min(s + step, start + n)
            exponent = torch.mm(feat_h[s:e], stencil.basis)  # [n, S] = -q / 2
            keep = exponent >= min_exponent
            if boundary:
                b = base[s:e]
                vx = ((b[:, :1] + stencil.ox) >= 0) & ((b[:, :1] + stencil.ox) < X)
                vy = ((b[:, 1:2] + stencil.oy) >= 0) & ((b[:, 1:2] + stencil.oy) < Y)
                vz = ((b[:, 2:] + stencil.oz) >= 0) & ((b[:, 2:] + stencil.oz) < Z)
                keep &= (vx[:, :, None, None] & vy[:, None, :, None] & vz[:, None, None, :]).reshape(
                    e - s, -1
                )
            gi, si = torch.nonzero(keep, as_tuple=True)
            if gi.numel() == 0:
                continue
            kernel = exponent[gi, si].exp_()  # [P] g at each kept voxel centre
            gi = gi + s
            index = lin_base[gi] + stencil.lin[si]
            vals = torch.empty(gi.numel(), NUM_FIELD_CHANNELS, dtype=torch.float64, device=u.device)
            torch.mul(coef[gi], kernel.unsqueeze(-1), out=vals[:, 1:])
            ag = kernel if alpha is None else kernel.mul_(alpha[gi])  # k is used up: in place from here
            vals[:, 0] = ag.clamp_max_(1.0 - config.eps).neg_().log1p_()
            if sign != 1.0:
                vals.mul_(sign)
            out.index_add_(0, index, vals)
            if touched is not None:
                touched[index] = True
            num_pairs += int(gi.numel())
        start += n
    return num_pairs


def ellipsoid_fields(g: Gaussians, grid: VoxelGridSpec, config: SplatConfig) -> Tensor:
    """``[V, 13]`` float64 field sums of ``g`` on ``grid`` with the ellipsoid cut-off, from scratch."""
    out = torch.zeros(grid.num_voxels, NUM_FIELD_CHANNELS, dtype=torch.float64, device=g.device)
    accumulate_ellipsoid_fields(g, grid, config, out)
    return out


def ellipsoid_fields_reference(g: Gaussians, grid: VoxelGridSpec, config: SplatConfig) -> Tensor:
    """Every Gaussian against every voxel centre, pairs with ``q > m^2`` dropped (slow; tests only)."""
    tg = TorchGrid.from_spec(grid, g.device, torch.float64)
    points = tg.centers().reshape(-1, 3)
    out = torch.zeros(points.shape[0], NUM_FIELD_CHANNELS, dtype=torch.float64)
    if len(g) == 0:
        return out
    g64 = Gaussians(*(t.double() for t in (g.means, g.scales, g.rotations, g.opacities, g.semantics)))
    R = g64.rotation_matrices()
    precision = (R / g64.scales.square().unsqueeze(-2)) @ R.transpose(-1, -2)
    w, alpha, c = mixture_weights(g64, grid.voxel_size, config)
    m2 = float(config.radius_sigmas) ** 2
    for i in range(len(g64)):
        d = points - g64.means[i]
        q = torch.einsum("vi,ij,vj->v", d, precision[i], d)
        kernel = torch.where(q <= m2, torch.exp(-0.5 * q), torch.zeros_like(q))
        ag = (alpha[i] * kernel).clamp_max(1.0 - config.eps)
        out[:, 0] += torch.log1p(-ag)
        out[:, 1] += w[i] * kernel
        out[:, 2:] += (w[i] * kernel).unsqueeze(-1) * c[i]
    return out
