"""Dense reference Gaussian-to-occupancy: every Gaussian against every voxel, no cut-off.

Slow (O(N V) memory in chunks of Gaussians) and written as directly from the formulas in
:mod:`perception.splatting.fields` as possible, in world metres, so the sparse path can be
checked against it (forward and backward). Use it on tiny cases only.
"""

from __future__ import annotations

import torch
from torch import Tensor

from gpocc_env.core.grid import VoxelGridSpec
from perception.gaussians.gaussians import Gaussians
from perception.splatting.config import DEFAULT_SPLAT_CONFIG, SplatConfig
from perception.splatting.fields import (
    TorchGrid,
    check_inputs,
    compose_probabilities,
    mixture_weights,
)


def dense_fields(
    g: Gaussians,
    points: Tensor,  # [V, 3] world query points
    voxel_size: float,
    config: SplatConfig,
    gaussians_per_chunk: int = 64,
) -> Tensor:
    """``[V, 13]`` sums ``(L, W, S)`` at every query point from every Gaussian."""
    fields = points.new_zeros(points.shape[0], 2 + g.semantics.shape[1])  # NUM_FIELD_CHANNELS indoors
    if len(g) == 0:
        return fields
    R = g.rotation_matrices()
    precision = (R / g.scales.square().unsqueeze(-2)) @ R.transpose(-1, -2)  # Sigma^-1 = R S^-2 R^T
    w, alpha, c = mixture_weights(g, voxel_size, config)
    for start in range(0, len(g), gaussians_per_chunk):
        sl = slice(start, start + gaussians_per_chunk)
        d = points.unsqueeze(0) - g.means[sl].unsqueeze(1)  # [n, V, 3]
        maha = torch.einsum("nvi,nij,nvj->nv", d, precision[sl], d)
        kernel = torch.exp(-0.5 * maha)  # g_i(x)
        free = (1.0 - alpha[sl, None] * kernel).clamp_min(config.eps)
        prior = w[sl, None] * kernel  # p_i(x)
        fields = fields + torch.cat(
            [
                torch.log(free).sum(0, keepdim=True).T,
                prior.sum(0).unsqueeze(-1),
                prior.T @ c[sl],
            ],
            dim=-1,
        )
    return fields


def gaussians_to_occupancy_dense(
    g: Gaussians, grid: VoxelGridSpec, config: SplatConfig = DEFAULT_SPLAT_CONFIG
) -> Tensor:
    """Reference ``[X, Y, Z, 12]`` occupancy probabilities (class 0 = empty); differentiable.

    Args:
        g: Gaussians in the world frame (the frame ``grid`` is placed in).
        grid: The voxel grid to evaluate on (its voxel centres are the query points).
        config: Only ``opacity_geometry`` and ``eps`` are used (there is no cut-off).
    """
    check_inputs(g, grid, config)
    tg = TorchGrid.from_spec(grid, g.device, g.dtype)
    fields = dense_fields(g, tg.centers().reshape(-1, 3), grid.voxel_size, config)
    return compose_probabilities(fields, grid.shape, config.eps)
