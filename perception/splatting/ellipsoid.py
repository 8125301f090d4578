"""Forward-only Gaussian-to-occupancy with the m-sigma *ellipsoid* cut-off (the mapper's fast splat).

The differentiable sparse splat (:mod:`perception.splatting.splat`) lets each Gaussian touch the
voxel cube of radius ``ceil(m max(s) / voxel)``: every pair it drops lies beyond ``m`` sigma. The
same guarantee holds for the pairs *inside* the cube that lie beyond ``m`` sigma too, and for the
GPOcc++ Gaussians (scales close to one voxel, flat) they are most of the cube: at ``m = 3`` the
ellipsoid ``q <= m^2`` holds ~41 voxel centres where the cube holds 343 (measured on the shipped
model's frames). This op keeps exactly the pairs with ``q <= m^2``:

1. Per Gaussian and grid axis the ellipsoid's extent ``m sigma_a`` (``sigma_a^2 = Sigma_aa`` in voxel
   units) bounds its box of voxels, clipped to the grid.
2. In every column ``(x, y)`` of the box the ellipsoid is an interval of ``z``: the voxel centres
   where the quadratic ``q(z) <= m^2`` (its two roots, clipped to the grid). The pairs are enumerated
   from these intervals, so the work follows the kept pairs (~41 per Gaussian for the shipped
   model's frames), not the box; each is tested exactly once more.
3. The 13 channels ``(log(1 - alpha g), p, p c)`` of the kept pairs are added, with a sign (+1 adds
   Gaussians, -1 removes them), into a caller's field: ``[V, 13]`` float64 sums (the from-scratch
   reference), or the running field's ``[V, 14]`` float32 sums whose 14th channel counts the pairs
   (+1 / -1 each), exact in float32, so that its owner can tell a voxel no Gaussian reaches any more
   and zero it (:class:`perception.mapping.field.OccupancyField`).

Against the dense reference (no cut-off) a dropped pair has ``g < exp(-m^2 / 2)`` (``e^-4.5`` =
0.011 at ``m = 3``), the bound the cube cut-off states too; against the cube splat the two differ
only by pairs with that bound. The values of a pair depend only on the Gaussian's parameters and
the grid (the pair geometry is float64 whatever the batch, so the same pairs are kept every time),
so subtracting a Gaussian removes what adding it put in, up to the rounding of the field's dtype.
No gradients.
"""

from __future__ import annotations

import torch
from torch import Tensor

from gpocc_env.core.grid import VoxelGridSpec
from perception.gaussians.gaussians import Gaussians
from perception.splatting.config import SplatConfig
from perception.splatting.fields import NUM_FIELD_CHANNELS, TorchGrid, check_inputs, mixture_weights
from perception.splatting.splat import _grid_axes, _precision

RUNNING_FIELD_CHANNELS: int = NUM_FIELD_CHANNELS + 1  # float32 (L, W, S) + the pair count
_CHUNK = 16384  # Gaussians per pass: ~1M pairs (~100 MB of float64 pair values) at most


def _grid_frame(
    g: Gaussians, tg: TorchGrid, precision: bool
) -> tuple[Tensor, Tensor, Tensor | None]:  # -> ([N, 3] grid coordinates, [N, 3] sigmas, [N, 3, 3] | None)
    """The means in grid coordinates, the std devs along the grid axes and (``precision``) the
    precision matrices, all in voxel units, from one rotation of the Gaussians' axes."""
    u, Rl = _grid_axes(g, tg)  # one rotation of the axes serves the box and the precision
    sigma = (Rl * (g.scales / tg.voxel_size).unsqueeze(-2)).square().sum(-1).sqrt()
    return u, sigma, _precision(Rl, g.scales, tg) if precision else None


def _box(
    u: Tensor, sigma: Tensor, config: SplatConfig
) -> tuple[Tensor, Tensor]:  # [N, 3] grid coordinates, [N, 3] sigmas -> ([N, 3] mean's voxel, [N, 3] reach)
    """Each Gaussian's box of voxels: its mean's voxel and the m-sigma extent along each grid axis."""
    reach = torch.floor(float(config.radius_sigmas) * sigma + 0.5).long()
    return torch.floor(u).long(), reach


def reaches_grid(
    g: Gaussians,  # world frame
    grid: VoxelGridSpec,
    config: SplatConfig,
    margin_voxels: int = 0,
) -> Tensor:  # -> [N] bool
    """Which Gaussians' m-sigma boxes (the boxes :func:`accumulate_ellipsoid_fields` enumerates)
    overlap ``grid`` grown by ``margin_voxels`` on every side.

    A Gaussian outside puts no pair on the grid: its field there is exactly zero.
    """
    if len(g) == 0:
        return torch.zeros(0, dtype=torch.bool, device=g.means.device)
    g = Gaussians(*(t.double() for t in g.tensors()))
    tg = TorchGrid.from_spec(grid, g.means.device, torch.float64)
    u, sigma, _ = _grid_frame(g, tg, precision=False)
    base, reach = _box(u, sigma, config)
    dims = torch.tensor(grid.shape, device=u.device)
    return ((base + reach >= -margin_voxels) & (base - reach <= dims - 1 + margin_voxels)).all(-1)


def _segments(counts: Tensor) -> tuple[Tensor, Tensor]:  # [R] >= 0 -> ([P] row, [P] position in row)
    """Row index and position within the row of every element of rows of ``counts`` elements."""
    rows = torch.repeat_interleave(torch.arange(counts.numel(), device=counts.device), counts)
    starts = torch.cumsum(counts, 0) - counts
    return rows, torch.arange(rows.numel(), device=counts.device) - starts[rows]


@torch.no_grad()
def accumulate_ellipsoid_fields(
    g: Gaussians,  # world frame
    grid: VoxelGridSpec,
    config: SplatConfig,
    out: Tensor,  # [V, 13] float64 sums (L, W, S), or [V, 14] float32 sums + pair count; C-order voxels
    sign: float = 1.0,
    touched: Tensor | None = None,  # [V] bool; set True at every voxel a kept pair reaches
) -> int:
    """Add ``sign`` times the ellipsoid-cut field sums of ``g`` into ``out``; returns the pair count.

    The kept pairs are enumerated exactly: per Gaussian and grid column ``(x, y)`` of its box the
    ellipsoid is an interval of ``z`` (the roots of a quadratic), clipped to the grid, so the work
    follows the pairs kept, not the box.
    """
    if len(g) == 0:
        return 0
    check_inputs(g, grid, config)
    layouts = {torch.float64: NUM_FIELD_CHANNELS, torch.float32: RUNNING_FIELD_CHANNELS}
    if out.dim() != 2 or out.shape[0] != grid.num_voxels or layouts.get(out.dtype) != out.shape[1]:
        raise ValueError(
            f"accumulate_ellipsoid_fields: out must be the grid's [{grid.num_voxels}, {NUM_FIELD_CHANNELS}] "
            f"float64 sums (L, W, S) or [{grid.num_voxels}, {RUNNING_FIELD_CHANNELS}] float32 sums + pair "
            f"count, got {list(out.shape)} {out.dtype}"
        )
    if len(g) > _CHUNK:
        return sum(
            accumulate_ellipsoid_fields(g[i : i + _CHUNK], grid, config, out, sign, touched)
            for i in range(0, len(g), _CHUNK)
        )
    shape = grid.shape
    _, Y, Z = shape
    dev = g.means.device
    # float64 throughout, element-wise per pair: a pair's value must not depend on which other
    # Gaussians share its batch, so that subtracting a Gaussian cancels adding it
    g = Gaussians(*(t.double() for t in g.tensors()))
    tg = TorchGrid.from_spec(grid, dev, torch.float64)
    u, sigma, A = _grid_frame(g, tg, precision=True)  # grid coordinates, sigmas, precision: voxel units
    assert A is not None
    m2 = float(config.radius_sigmas) ** 2
    base, reach = _box(u, sigma, config)
    dims = torch.tensor(shape, device=dev)
    lo = torch.maximum(base - reach, torch.zeros_like(base))  # [N, 3] voxel box clipped to the grid
    hi = torch.minimum(base + reach, dims - 1)
    keep = torch.nonzero((hi >= lo).all(-1)).squeeze(-1)
    if keep.numel() == 0:
        return 0
    sel = lambda t: t.index_select(0, keep)  # noqa: E731  (index_select: ~3x a gather by [])
    g, u, A, lo, hi = g[keep], sel(u), sel(A), sel(lo), sel(hi)
    w, alpha, c = mixture_weights(g, grid.voxel_size, config)
    coef = torch.cat([w.unsqueeze(-1), w.unsqueeze(-1) * c], dim=-1)  # [N, 12] (W, S)
    alpha = alpha if config.geometry_reads_opacity else None
    # q(d) = d^T A d, d = voxel centre - mean (voxel units). Its shadow on the xy plane is the ellipse
    # of the Schur complement P = A_xy - A_xz A_zx / A_zz; its shadow on x is |dx| <= m sigma_x.
    a = A[:, 2, 2]
    p00 = A[:, 0, 0] - A[:, 0, 2] ** 2 / a
    p01 = A[:, 0, 1] - A[:, 0, 2] * A[:, 1, 2] / a
    p11 = A[:, 1, 1] - A[:, 1, 2] ** 2 / a
    eps = 1e-9  # the intervals are widened a hair; every pair is tested exactly at the end
    # 1. rows (Gaussian, x): the x range of the box
    gx, k = _segments(hi[:, 0] - lo[:, 0] + 1)
    x = lo[gx, 0] + k
    dx = x.double() + 0.5 - u[gx, 0]
    # 2. rows (Gaussian, x, y): the y-interval of the shadow ellipse, p11 dy^2 + 2 p01 dx dy + p00 dx^2 <= m^2
    b1, c1, a1 = p01[gx] * dx, p00[gx] * dx * dx - m2, p11[gx]
    disc = b1 * b1 - a1 * c1
    root = disc.clamp_min(0.0).sqrt()
    y_lo = torch.maximum(torch.ceil((-b1 - root) / a1 + u[gx, 1] - 0.5 - eps).long(), lo[gx, 1])
    y_hi = torch.minimum(torch.floor((-b1 + root) / a1 + u[gx, 1] - 0.5 + eps).long(), hi[gx, 1])
    counts = torch.where(disc >= 0, (y_hi - y_lo + 1).clamp_min(0), torch.zeros_like(y_hi))
    rx, k = _segments(counts)
    y = y_lo[rx] + k
    gi, dx = gx[rx], dx[rx]
    dy = y.double() + 0.5 - u[gi, 1]
    # 3. the z-interval in each column: a dz^2 + 2 b dz + c0 <= m^2
    Ag = A.index_select(0, gi)
    az = Ag[:, 2, 2]
    b = Ag[:, 0, 2] * dx + Ag[:, 1, 2] * dy
    c0 = Ag[:, 0, 0] * dx * dx + 2.0 * Ag[:, 0, 1] * dx * dy + Ag[:, 1, 1] * dy * dy
    disc = b * b - az * (c0 - m2)
    root = disc.clamp_min(0.0).sqrt()
    z_lo = torch.ceil((-b - root) / az + u[gi, 2] - 0.5 - eps).long().clamp_min(0)
    z_hi = torch.floor((-b + root) / az + u[gi, 2] - 0.5 + eps).long().clamp_max(Z - 1)
    counts = torch.where(disc >= 0, (z_hi - z_lo + 1).clamp_min(0), torch.zeros_like(z_hi))
    # per column, what each of its pairs needs, packed so that a pair reads one row (one gather)
    dz0 = z_lo.double() + 0.5 - u[gi, 2]  # dz of the column's first pair
    column = torch.stack([c0, az, 2.0 * b, dz0, ((x[rx] * Y + y) * Z + z_lo).double()], dim=-1)
    row, k = _segments(counts)
    if row.numel() == 0:
        return 0
    per_pair = column.index_select(0, row)  # [P, 5]
    gp = gi.index_select(0, row)
    kf = k.double()
    dz = per_pair[:, 3] + kf
    # element-wise from the column's values: the same bits whatever the batch
    q = per_pair[:, 0] + dz * (per_pair[:, 1] * dz + per_pair[:, 2])
    index = per_pair[:, 4].long() + k
    inside = q <= m2
    if not bool(inside.all()):
        q, gp, index = q[inside], gp[inside], index[inside]
    kernel = torch.exp(-0.5 * q)  # [P] g at each kept voxel centre
    vals = torch.empty(index.numel(), out.shape[1], dtype=out.dtype, device=dev)
    dt = out.dtype
    torch.mul(coef.to(dt).index_select(0, gp), kernel.to(dt).unsqueeze(-1), out=vals[:, 1:NUM_FIELD_CHANNELS])
    # the kernel is used up: in place from here
    ag = kernel if alpha is None else kernel.mul_(alpha.index_select(0, gp))
    vals[:, 0] = ag.clamp_max_(1.0 - config.eps).neg_().log1p_()
    if out.shape[1] == RUNNING_FIELD_CHANNELS:
        vals[:, NUM_FIELD_CHANNELS] = 1.0  # the pair count
    if sign != 1.0:
        vals.mul_(sign)
    out.index_add_(0, index, vals)
    if touched is not None:
        touched[index] = True
    return int(index.numel())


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
