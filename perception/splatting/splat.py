"""Sparse Gaussian-to-occupancy (paper sec:gs2occ): each Gaussian touches only the voxels near it.

The formulas are GaussianFormer-2's (see :mod:`perception.splatting.fields`). Instead of its CUDA
extension this is pure PyTorch:

1. Means go to continuous grid coordinates ``u`` (voxel ``(i, j, k)`` has its centre at ``(i, j, k)
   + 0.5``) and precisions to grid units, ``A = Rl diag(voxel^2 / s^2) Rl^T`` with
   ``Rl = R_grid^T R_i``, once per Gaussian.
2. A Gaussian in voxel ``b = floor(u)`` touches the voxel cube ``b + o``, ``o in [-r, r]^3``,
   ``r = ceil(m max(s) / voxel)``. With ``f = b + 0.5 - u`` the Mahalanobis term is
   ``q(o) = f^T A f + 2 o^T A f + o^T A o``: a ``[n, 10] @ [10, (2r+1)^3]`` matrix product per group
   of Gaussians sharing ``r`` (Gaussians are sorted by ``r``; chunks hold at most
   ``max_pairs_per_chunk`` pairs, so memory is bounded whatever N is).
3. The 13 per-pair channels ``(log(1 - alpha g), p, p c)`` are accumulated with ``index_add_``
   per chunk (the geometry channel and the 12 mixture channels, each from a contiguous buffer);
   out-of-grid pairs go to a spare row that is dropped.

Against the dense reference the only differences are the cut-off (pairs outside the cube, all
beyond ``m`` sigma, so each dropped ``g < exp(-m^2 / 2)``) and kernel values below 1e-20 (float32)
set to exactly 0 (see ``_MIN_EXPONENT``).

Gradients come from a custom ``autograd.Function`` that recomputes the pairs chunk by chunk in the
backward pass (nothing pair-sized is kept between passes) and reduces per-Gaussian gradients with
batched matrix products; the per-Gaussian terms in step 1 are differentiated by autograd.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor
from torch.autograd.function import once_differentiable

from gpocc_env.core.grid import VoxelGridSpec
from perception.gaussians.gaussians import Gaussians
from perception.splatting.config import DEFAULT_SPLAT_CONFIG, SplatConfig
from perception.splatting.fields import (
    TorchGrid,
    check_inputs,
    compose_probabilities,
    mixture_weights,
)


@dataclass(frozen=True)
class Stencil:
    """A box of voxel offsets ``ox x oy x oz`` shared by a chunk of Gaussians."""

    ox: Tensor  # [nx] int64
    oy: Tensor  # [ny] int64
    oz: Tensor  # [nz] int64
    basis: Tensor  # [10, S] monomials (1, o, o o^T) matching the feature layout of _quadratic_features
    lin: Tensor  # [S] int64 linear-index offsets

    @staticmethod
    def box(ox: Tensor, oy: Tensor, oz: Tensor, shape: tuple[int, int, int], dtype: torch.dtype) -> Stencil:
        gx, gy, gz = torch.meshgrid(ox, oy, oz, indexing="ij")
        x, y, z = (t.reshape(-1).to(dtype) for t in (gx, gy, gz))
        basis = torch.stack([torch.ones_like(x), x, y, z, x * x, y * y, z * z, x * y, x * z, y * z])
        lin = (gx * shape[1] + gy).reshape(-1) * shape[2] + gz.reshape(-1)
        return Stencil(ox, oy, oz, basis, lin)

    @property
    def size(self) -> int:
        return int(self.lin.numel())


@dataclass(frozen=True)
class Chunk:
    """Gaussians ``[start, stop)`` (in the plan's sorted order) against one stencil.

    ``interior`` chunks hold only Gaussians whose whole stencil lies inside the grid, so their
    pairs need no bounds mask.
    """

    start: int
    stop: int
    stencil: Stencil
    interior: bool

    @property
    def num_pairs(self) -> int:
        return (self.stop - self.start) * self.stencil.size


@dataclass(frozen=True)
class SplatPlan:
    """Which Gaussians touch the grid, their base voxels, and the chunks to process."""

    order: Tensor  # [K] indices into the input Gaussians, sorted by (radius, boundary)
    base: Tensor  # [K, 3] int64 voxel containing each (sorted) mean
    chunks: tuple[Chunk, ...]
    shape: tuple[int, int, int]

    @property
    def num_pairs(self) -> int:
        return sum(c.num_pairs for c in self.chunks)

    @property
    def max_chunk_pairs(self) -> int:
        return max((c.num_pairs for c in self.chunks), default=0)


# Pairs per working chunk (when max_pairs_per_chunk allows): the pair buffers are allocated once
# per call and reused by every chunk; chunks this large keep the number of (multi-threaded) torch
# ops per call small, which matters when the cores are shared, and cost nothing single-threaded.
_WORK_PAIRS: int = 1 << 20


def _quadratic_features(g: Gaussians, tg: TorchGrid) -> tuple[Tensor, Tensor]:
    """Grid coordinates and Mahalanobis coefficients, differentiable in means, scales and rotations.

    Returns:
        ``(u [N, 3], A [N, 3, 3])``: continuous grid coordinates of the means and precisions in grid
        (voxel) units.
    """
    u, Rl = _grid_axes(g, tg)
    return u, _precision(Rl, g.scales, tg)


def _grid_axes(g: Gaussians, tg: TorchGrid) -> tuple[Tensor, Tensor]:  # -> ([N, 3] voxels, [N, 3, 3])
    """The means in continuous grid coordinates and the Gaussians' axes in the grid frame."""
    u = ((g.means - tg.origin) @ tg.rotation) / tg.voxel_size
    return u, tg.rotation.T @ g.rotation_matrices()


def _precision(Rl: Tensor, scales: Tensor, tg: TorchGrid) -> Tensor:  # [N, 3, 3], [N, 3] -> [N, 3, 3]
    """The precision matrices in grid (voxel) units from the axes in the grid frame and the scales."""
    return (Rl * (tg.voxel_size / scales).square().unsqueeze(-2)) @ Rl.transpose(-1, -2)


def _features(u: Tensor, A: Tensor, base: Tensor) -> Tensor:  # -> [K, 10]
    """Coefficients of ``q(o)`` against the basis ``(1, ox, oy, oz, ox^2, oy^2, oz^2, oxoy, oxoz, oyoz)``."""
    f = base.to(u.dtype) + 0.5 - u
    Af = (A @ f.unsqueeze(-1)).squeeze(-1)
    fAf = (f * Af).sum(-1, keepdim=True)
    quad = torch.stack(
        [A[:, 0, 0], A[:, 1, 1], A[:, 2, 2], 2 * A[:, 0, 1], 2 * A[:, 0, 2], 2 * A[:, 1, 2]], dim=-1
    )
    return torch.cat([fAf, 2 * Af, quad], dim=-1)


def build_plan(g: Gaussians, u: Tensor, grid: VoxelGridSpec, config: SplatConfig) -> SplatPlan:
    """Radii, culling of Gaussians whose cube misses the grid, and chunking by radius."""
    shape = grid.shape
    dims = torch.tensor(shape, device=u.device)
    with torch.no_grad():
        base = torch.floor(u).long()
        radius = (
            torch.ceil(config.radius_sigmas * g.scales.amax(dim=-1).double() / grid.voxel_size)
            .long()
            .clamp_min(1)
        )
        lo, hi = base - radius[:, None], base + radius[:, None]
        touches = ((hi >= 0) & (lo < dims)).all(dim=-1)
        boundary = ~((lo >= 0) & (hi < dims)).all(dim=-1)
        kept = torch.nonzero(touches).squeeze(-1)
        key_sorted, perm = torch.sort(radius[kept] * 2 + boundary[kept].long(), stable=True)
        order = kept[perm]
        base = base[order]
    chunks: list[Chunk] = []
    keys, counts = torch.unique_consecutive(key_sorted, return_counts=True)
    work = min(config.max_pairs_per_chunk, _WORK_PAIRS)
    start = 0
    for key, n in zip(keys.tolist(), counts.tolist(), strict=True):
        r, interior = key // 2, key % 2 == 0
        side = 2 * r + 1
        if side**3 <= config.max_pairs_per_chunk:
            offs = torch.arange(-r, r + 1, device=u.device)
            stencil = Stencil.box(offs, offs, offs, shape, u.dtype)
            step = max(1, work // stencil.size)
            chunks += [
                Chunk(s, min(s + step, start + n), stencil, interior) for s in range(start, start + n, step)
            ]
        else:  # very large Gaussians: one at a time, stencil clipped to the grid, in x slabs
            for i in range(start, start + n):
                b = base[i].tolist()
                lo_i = [max(-r, -b[a]) for a in range(3)]
                hi_i = [min(r, shape[a] - 1 - b[a]) for a in range(3)]
                plane = (hi_i[1] - lo_i[1] + 1) * (hi_i[2] - lo_i[2] + 1)
                slab = max(1, config.max_pairs_per_chunk // plane)
                oy = torch.arange(lo_i[1], hi_i[1] + 1, device=u.device)
                oz = torch.arange(lo_i[2], hi_i[2] + 1, device=u.device)
                for x0 in range(lo_i[0], hi_i[0] + 1, slab):
                    ox = torch.arange(x0, min(x0 + slab, hi_i[0] + 1), device=u.device)
                    chunks.append(Chunk(i, i + 1, Stencil.box(ox, oy, oz, shape, u.dtype), True))
        start += n
    return SplatPlan(order=order, base=base, chunks=tuple(chunks), shape=shape)


def _chunk_index(plan: SplatPlan, chunk: Chunk) -> Tensor:  # -> [n, S] int64 (V = out of grid)
    """Linear voxel index of every pair of the chunk; pairs outside the grid map to the spare row V."""
    X, Y, Z = plan.shape
    b = plan.base[chunk.start : chunk.stop]
    st = chunk.stencil
    lin = ((b[:, 0] * Y + b[:, 1]) * Z + b[:, 2]).unsqueeze(-1) + st.lin
    if chunk.interior:
        return lin
    vx = ((b[:, :1] + st.ox) >= 0) & ((b[:, :1] + st.ox) < X)
    vy = ((b[:, 1:2] + st.oy) >= 0) & ((b[:, 1:2] + st.oy) < Y)
    vz = ((b[:, 2:] + st.oz) >= 0) & ((b[:, 2:] + st.oz) < Z)
    valid = (vx[:, :, None, None] & vy[:, None, :, None] & vz[:, None, None, :]).reshape(b.shape[0], -1)
    return lin.masked_fill_(~valid, X * Y * Z)


# Below these exponents the kernel is set to exactly 0 (float32: g < 1e-20, about 9.6 sigma;
# float64: g < 1e-300): far below the precision of any sum, and it keeps subnormal numbers, which
# make every later float op many times slower on a CPU, out of the pipeline.
_MIN_EXPONENT = {torch.float32: -46.0, torch.float64: -690.0}


def _kernel(feat_h: Tensor, basis: Tensor) -> Tensor:  # [n, 10] @ [10, S] -> [n, S]
    """``g = exp(-q / 2)`` of every pair of a chunk (``feat_h`` holds the coefficients of ``-q / 2``)."""
    exponent = torch.mm(feat_h, basis)
    tiny = exponent < _MIN_EXPONENT.get(exponent.dtype, -46.0)
    return exponent.exp_().masked_fill_(tiny, 0.0)


class _StencilScatter(torch.autograd.Function):
    """Pairs -> ``[V + 1, 13]`` sums; backward recomputes the pairs chunk by chunk.

    Inputs per (sorted) Gaussian: ``feat [K, 10]`` coefficients of q, ``alpha [K]`` geometry factor
    (None: 1, GaussianFormer-2's default),
    ``coef [K, 12]`` = ``(w, w c_1 .. w c_11)``. Per pair with kernel ``k = exp(-q / 2)`` the channels
    are ``(log(1 - clamp(alpha k)), coef * k)``.
    """

    @staticmethod
    def forward(ctx, feat: Tensor, alpha: Tensor | None, coef: Tensor, plan: SplatPlan, eps: float) -> Tensor:
        num_rows = math.prod(plan.shape) + 1
        geometry = feat.new_zeros(num_rows)  # channel 0, L = sum log(1 - alpha k)
        n_mix = coef.shape[1]  # mixture channels (W, S): 12 indoor, 17 outdoor
        mixture = feat.new_zeros(num_rows, n_mix)  # channels 1..12, (W, S) = sum coef k
        coef13 = torch.cat([torch.ones_like(coef[:, :1]), coef], dim=-1).unsqueeze(1)  # [K, 1, 13]
        feat_h = feat * -0.5
        workspace = feat.new_empty(plan.max_chunk_pairs * n_mix)  # reused by every chunk
        for chunk in plan.chunks:
            sl, n, s = slice(chunk.start, chunk.stop), chunk.stop - chunk.start, chunk.stencil.size
            index = _chunk_index(plan, chunk).reshape(-1)
            kernel = _kernel(feat_h[sl], chunk.stencil.basis)  # g_i at each voxel of the cube
            vals = workspace[: n * s * n_mix].view(n, s, n_mix)
            torch.bmm(kernel.unsqueeze(-1), coef13[sl, :, 1:], out=vals)  # outer product k coef, contiguous
            mixture.index_add_(0, index, vals.view(-1, n_mix))
            ag = kernel if alpha is None else kernel * alpha[sl, None]  # in place below: k is used up
            geometry.index_add_(0, index, ag.clamp_max_(1.0 - eps).neg_().log1p_().view(-1))
        out = torch.cat([geometry.unsqueeze(-1), mixture], dim=-1)
        ctx.save_for_backward(feat_h, coef13, alpha if alpha is not None else feat_h.new_ones(feat.shape[0]))
        ctx.unit_alpha = alpha is None
        ctx.plan, ctx.eps = plan, eps
        return out

    @staticmethod
    @once_differentiable
    def backward(ctx, grad_out: Tensor):
        feat_h, coef13, alpha = ctx.saved_tensors
        plan, eps = ctx.plan, ctx.eps
        grad_feat_h, grad_alpha = torch.zeros_like(feat_h), torch.zeros_like(alpha)
        grad_coef13 = torch.zeros_like(coef13.squeeze(1))
        grad_out = grad_out.contiguous()
        sem_coef = coef13.transpose(1, 2).clone()  # [K, 13, 1]
        sem_coef[:, 0] = 0.0  # channel 0 is the geometry term, handled apart
        n_fields = grad_out.shape[1]  # NUM_FIELD_CHANNELS for the indoor classes
        workspace = grad_out.new_empty(plan.max_chunk_pairs * n_fields)
        for chunk in plan.chunks:
            sl, n, s = slice(chunk.start, chunk.stop), chunk.stop - chunk.start, chunk.stencil.size
            basis = chunk.stencil.basis
            G = workspace[: n * s * n_fields].view(n * s, n_fields)
            torch.index_select(grad_out, 0, _chunk_index(plan, chunk).reshape(-1), out=G)
            G = G.view(n, s, n_fields)
            kernel = _kernel(feat_h[sl], basis)
            free = 1.0 - alpha[sl, None] * kernel
            # d log(1 - a k) / d(a k) = -1 / (1 - a k), zero where the clamp at 1 - eps is active
            # (the dense path's clamp_min has the same subgradient).
            d_ag = torch.where(free > eps, -G[..., 0] / free, torch.zeros_like(free))
            grad_alpha[sl] += (d_ag * kernel).sum(-1)
            d_kernel = torch.bmm(G, sem_coef[sl]).squeeze(-1) + d_ag * alpha[sl, None]
            grad_coef13[sl] += torch.bmm(kernel.unsqueeze(1), G).squeeze(1)
            grad_feat_h[sl] += (d_kernel * kernel) @ basis.T  # dk/dq_h = k, q_h = feat_h . basis
        return grad_feat_h * -0.5, None if ctx.unit_alpha else grad_alpha, grad_coef13[:, 1:], None, None


def splat_fields(g: Gaussians, grid: VoxelGridSpec, config: SplatConfig = DEFAULT_SPLAT_CONFIG) -> Tensor:
    """``[V, 13]`` per-voxel sums ``(L, W, S)`` of the sparse superposition (see module docstring)."""
    check_inputs(g, grid, config)
    tg = TorchGrid.from_spec(grid, g.device, g.dtype)
    u, A = _quadratic_features(g, tg)
    plan = build_plan(g, u, grid, config)
    if plan.order.numel() == 0:
        # Nothing touches the grid; keep the graph connected so .backward() still works.
        connect = sum(t.sum() for t in (g.means, g.scales, g.rotations, g.opacities, g.semantics))
        return g.means.new_zeros(tg.num_voxels, 2 + g.semantics.shape[1]) + 0.0 * connect
    w, alpha, c = mixture_weights(g, grid.voxel_size, config)
    o = plan.order
    feat = _features(u[o], A[o], plan.base)
    # (w, w c): the mixture prior and the weighted semantics, per (sorted) Gaussian
    coef = torch.cat([w.unsqueeze(-1), w.unsqueeze(-1) * c], dim=-1)[o]
    fields = _StencilScatter.apply(
        feat, alpha[o] if config.geometry_reads_opacity else None, coef, plan, config.eps
    )
    return fields[:-1]


def gaussians_to_occupancy(
    g: Gaussians, grid: VoxelGridSpec, config: SplatConfig = DEFAULT_SPLAT_CONFIG
) -> Tensor:
    """Semantic occupancy of Gaussians on a voxel grid (GaussianFormer-2 superposition, sec:gs2occ).

    Args:
        g: Gaussians in the frame ``grid`` is placed in (world, for both the yawed local grid and
            the axis-aligned scene grid).
        grid: The voxel grid (origin, voxel size, shape, grid-to-world rotation).
        config: Cut-off radius, geometry mode, chunk size, eps.

    Returns:
        ``[X, Y, Z, 12]`` probabilities, class 0 = empty, rows sum to 1; differentiable with respect
        to means, scales, rotations, opacities and semantics. Voxels no Gaussian touches are empty
        with probability 1.
    """
    fields = splat_fields(g, grid, config)
    return compose_probabilities(fields, grid.shape, config.eps)
