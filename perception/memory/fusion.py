"""Attribute fusion of the Gaussian memory (paper sec:online) and the bounded mode's merge.

The paper's confidence-weighted update of a memory Gaussian ``i`` with its new neighbours ``N(i)``:

    theta_i <- (gamma p_i theta_i + (1 - gamma) sum_j p_j theta_j)
               / (gamma p_i + (1 - gamma) sum_j p_j),      theta in {mu, Sigma, a, c}

with ``p`` the top-1 semantic confidence. ``Sigma`` is averaged as a matrix (the paper's choice)
and converted back to scales and a rotation by an eigendecomposition (in closed form,
:mod:`perception.memory.eigen3`); ``c`` are the semantic
logits (the Gaussians' semantic feature).

The bounded mode's budget merge reduces several Gaussians of a cell to one by moment matching
(weights ``p``): the mean is the weighted mean and the covariance includes the spread of the means,
so the merged Gaussian still covers the space its parts covered.
"""

from __future__ import annotations

import torch
from torch import Tensor

from perception.gaussians.gaussians import Gaussians
from perception.gaussians.quaternions import rotmat_to_quat
from perception.memory.eigen3 import symmetric_eigh3

_MIN_VARIANCE = 1e-10  # m^2: floor on eigenvalues so a degenerate average stays a valid Gaussian


def covariances_to_scales_rotations(cov: Tensor) -> tuple[Tensor, Tensor]:  # [N, 3, 3] -> [N, 3], [N, 4]
    """Scales (std devs) and unit quaternions with ``R diag(s^2) R^T = cov`` (closed form, eigen3.py)."""
    evals, evecs = symmetric_eigh3(cov)
    # eigh may return a reflection; flip one axis to make it a proper rotation
    flip = torch.linalg.det(evecs) < 0
    evecs = torch.where(
        flip[:, None, None], evecs * torch.tensor([1.0, 1.0, -1.0], dtype=cov.dtype, device=cov.device), evecs
    )
    return evals.clamp_min(_MIN_VARIANCE).sqrt(), rotmat_to_quat(evecs)


def fuse_into_memory(
    memory: Gaussians,  # [U] the memory Gaussians that have new neighbours
    new: Gaussians,  # [P] one new neighbour per pair
    target: Tensor,  # [P] int64 index into ``memory`` of each pair
    gamma: float,
) -> Gaussians:
    """The paper's update of each memory Gaussian from its new neighbours.

    Returns:
        The ``U`` fused memory Gaussians.
    """
    p_mem = gamma * memory.confidence()  # [U]
    p_new = (1.0 - gamma) * new.confidence()  # [P]
    weight = p_mem.index_add(0, target, p_new)

    def fuse(mem_value: Tensor, new_value: Tensor) -> Tensor:
        shape = (-1,) + (1,) * (mem_value.dim() - 1)
        acc = (p_mem.view(shape) * mem_value).index_add(0, target, p_new.view(shape) * new_value)
        return acc / weight.view(shape)

    cov = fuse(memory.covariances(), new.covariances())
    scales, rotations = covariances_to_scales_rotations(cov)
    return Gaussians(
        means=fuse(memory.means, new.means),
        scales=scales,
        rotations=rotations,
        opacities=fuse(memory.opacities, new.opacities),
        semantics=fuse(memory.semantics, new.semantics),
    )


def merge_by_moments(
    keep: Gaussians,  # [K] Gaussians that absorb others
    absorbed: Gaussians,  # [A] Gaussians merged away
    target: Tensor,  # [A] int64 index into ``keep``
) -> Gaussians:
    """Moment-matched merge of each kept Gaussian with the Gaussians assigned to it (weights p).

    Returns:
        The ``K`` merged Gaussians (a kept Gaussian with nothing assigned is returned unchanged).
    """
    w_keep, w_abs = keep.confidence(), absorbed.confidence()
    weight = w_keep.index_add(0, target, w_abs)

    def mean_of(keep_value: Tensor, abs_value: Tensor) -> Tensor:
        shape = (-1,) + (1,) * (keep_value.dim() - 1)
        acc = (w_keep.view(shape) * keep_value).index_add(0, target, w_abs.view(shape) * abs_value)
        return acc / weight.view(shape)

    mean = mean_of(keep.means, absorbed.means)
    d_keep = keep.means - mean
    d_abs = absorbed.means - mean[target]
    second = mean_of(
        keep.covariances() + d_keep.unsqueeze(-1) * d_keep.unsqueeze(-2),
        absorbed.covariances() + d_abs.unsqueeze(-1) * d_abs.unsqueeze(-2),
    )
    scales, rotations = covariances_to_scales_rotations(second)
    return Gaussians(
        means=mean,
        scales=scales,
        rotations=rotations,
        opacities=mean_of(keep.opacities, absorbed.opacities),
        semantics=mean_of(keep.semantics, absorbed.semantics),
    )


def merge_consecutive(
    g: Gaussians,  # [N] world, runs of ``group`` consecutive Gaussians
    group: int,
    keep: Tensor | None = None,  # [N] bool, the Gaussians that take part (None: all)
) -> Gaussians:
    """Moment-matched merge of every ``group`` consecutive Gaussians into one (weights p).

    The learned mapper's per-ray budget: the model emits its K anchors of a ray consecutively
    (sec:ray), so ``group = K / n`` leaves ``n`` Gaussians per ray, each covering the stretch of the
    ray its parts covered. The same merge as :func:`merge_by_moments` with the first Gaussian of a
    group kept and the others absorbed, in one reshape.

    With ``keep`` (the mapper's opacity pruning, sec:gs2occ, applied before the merge): a Gaussian
    not kept has weight 0, so each output is the merge of its group's kept Gaussians, and a group
    with none kept is dropped.

    Args:
        g: ``[N]`` Gaussians, ``N`` a multiple of ``group``.
        group: Gaussians merged into each output one (1 returns ``g``, or its kept ones).
        keep: ``[N]`` bool mask of the Gaussians that take part, or None for all.

    Returns:
        ``[N / group]`` Gaussians (without ``keep``), else one per group with a kept Gaussian, in order.
    """
    if group < 1 or len(g) % group:
        raise ValueError(f"merge_consecutive: {len(g)} Gaussians do not split into groups of {group}")
    if keep is not None and keep.shape != (len(g),):
        raise ValueError(f"merge_consecutive: keep must be a [{len(g)}] bool mask, got {tuple(keep.shape)}")
    if group == 1:
        return g if keep is None else g[keep]
    n = len(g) // group
    w = g.confidence().view(n, group)
    if keep is not None:
        w = w * keep.view(n, group).to(w.dtype)
    weight = w.sum(1).clamp_min(torch.finfo(w.dtype).tiny)  # a group with nothing kept: 0 / tiny = 0

    def mean_of(value: Tensor) -> Tensor:  # [N, ...] -> [n, ...]
        v = value.reshape(n, group, *value.shape[1:])
        shape = (n, group) + (1,) * (v.dim() - 2)
        return (w.view(shape) * v).sum(1) / weight.view((n,) + (1,) * (v.dim() - 2))

    mean = mean_of(g.means)
    d = (g.means.view(n, group, 3) - mean.unsqueeze(1)).reshape(-1, 3)
    second = mean_of(g.covariances() + d.unsqueeze(-1) * d.unsqueeze(-2))
    opacities, semantics = mean_of(g.opacities), mean_of(g.semantics)
    if keep is not None:  # a group with nothing kept has a zero average: drop it before the eigensolve
        live = keep.view(n, group).any(1)
        mean, second, opacities, semantics = mean[live], second[live], opacities[live], semantics[live]
    scales, rotations = covariances_to_scales_rotations(second)
    return Gaussians(means=mean, scales=scales, rotations=rotations, opacities=opacities, semantics=semantics)
