"""An opacity target: a Gaussian whose centre lies in an occupied voxel is opaque, one in an empty voxel is not.

The paper prunes Gaussians of opacity below tau = 0.01 at inference (sec:gs2occ). In our splat the
geometry ignores the opacity (``opacity_geometry=False``, GaussianFormer-2), so the objective of
paper eq. loss gives the opacity of a class a gradient only where that class competes with another
one in a voxel; a ceiling's Gaussians seldom compete and their opacity drifts to ~0, and pruning
then deletes the ceiling (benchmarks/results/perception.md, tenth session, "Why pruning removes
whole classes"). This term, our addition and off by default (``LossConfig.opacity_weight`` = 0),
gives every Gaussian a target from the ground truth it is trained on,

    L_opa = mean over Gaussians of BCE(a_i, [label(voxel(mu_i)) != empty]),

over the Gaussians whose centre lies in a scored voxel of the frame's local grid (inside the grid,
inside the camera frustum, label known). The voxel lookup takes no gradient: the centres are
trained by the occupancy terms, the opacity by this one (and by its share of the class vote).

:func:`opacity_sparsity` is the other way to make the pruning work, also our addition and off by
default (``LossConfig.opacity_sparsity_weight`` = 0): the mean opacity, an L1 penalty as in the
compaction of 3D Gaussian splats. With the opacity in the splat's geometry
(``SplatConfig.opacity_geometry``, occupancy ``1 - prod(1 - a_i g_i)``) the occupancy terms hold up
the opacity of the Gaussians a voxel needs, and the penalty pulls down the rest, of which K per ray
leave many (paper sec:gs2occ: "low-contribution Gaussians"); without it nothing holds any opacity up.
Two forms (``LossConfig.opacity_sparsity``):

- ``"l1"``: ``mean_i a_i``. Through the sigmoid its pull on the logit is ``a (1 - a)``, which fades
  as ``a`` nears 0: opacities sink together and few cross the pruning threshold.
- ``"log"``: ``mean_i log(1 + a_i / tau) / log(1 + 1 / tau)`` with the pruning's ``tau`` = 0.01, the
  reweighted L1 (a smooth count of the Gaussians above ``tau``; 1 at ``a = 1`` like the L1). Its
  pull on the logit, ``a (1 - a) / ((a + tau) log(1 + 1 / tau))``, stays ~``1 / log(1 + 1 / tau)``
  down to ``a ~ tau`` and fades at ``a ~ 1``: it sends the weak Gaussians below ``tau`` and leaves
  the opaque ones, which is what the pruning needs.
- ``"log_occluded"``: the log form on the Gaussians *behind* an opaque one only. The K anchors of a
  ray run from the visible surface backwards (sec:ray), so a ray's Gaussians are ordered front to
  back; Gaussian k's penalty is weighted by ``1 - prod_{j<k} (1 - a_j)`` (no gradient), the share
  of the ray its front neighbours already block. The first Gaussian of a ray, which makes the
  visible surface, is not pulled at all, the ones behind an opaque front are pulled as by ``"log"``:
  the paper's "low-contribution Gaussians" (sec:gs2occ) are those a surface already hides. The
  mean is over all Gaussians, so the weights compare with the other forms.
"""

from __future__ import annotations

import math
import typing
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from gpocc_env.core.grid import VoxelGridSpec
from perception.losses.focal import IGNORE_INDEX

_EPS: float = 1e-6
SparsityForm = Literal["l1", "log", "log_occluded"]
SPARSITY_FORMS: tuple[str, ...] = typing.get_args(SparsityForm)
SPARSITY_TAU: float = 0.01  # the paper's pruning threshold (sec:gs2occ)


def surface_targets(
    means: Tensor,  # [N, 3] world
    labels: Tensor,  # [X, Y, Z] int class ids, 0 = empty, 255 = unknown
    mask: Tensor,  # [X, Y, Z] bool: voxels inside the camera frustum
    grid: VoxelGridSpec,
) -> tuple[Tensor, Tensor]:  # -> (target [N] float 0 / 1, scored [N] bool)
    """Whether each centre lies in an occupied voxel, and whether that voxel is scored at all."""
    idx, inside = grid.world_to_index(means.detach().cpu().double().numpy())
    idx = np.clip(idx, 0, np.asarray(grid.shape) - 1)
    flat = torch.from_numpy(np.ravel_multi_index(idx.T, grid.shape)).to(labels.device)
    label = labels.reshape(-1)[flat].long()
    scored = torch.from_numpy(inside).to(labels.device) & mask.reshape(-1)[flat].bool()
    scored &= label != IGNORE_INDEX
    return (label > 0).to(means.dtype), scored


def opacity_surface_loss(
    means: Tensor,  # [N, 3] world
    opacities: Tensor,  # [N] in (0, 1)
    labels: Tensor,  # [X, Y, Z] int class ids, 0 = empty, 255 = unknown
    mask: Tensor,  # [X, Y, Z] bool: voxels inside the camera frustum
    grid: VoxelGridSpec,
) -> tuple[Tensor, int]:  # -> (sum of the BCE over the scored Gaussians, their count)
    """The BCE of the module docstring, summed (the caller averages over a batch)."""
    target, scored = surface_targets(means, labels, mask, grid)
    a = opacities[scored].clamp(_EPS, 1.0 - _EPS)
    return F.binary_cross_entropy(a, target[scored], reduction="sum"), int(scored.sum())


def occlusion_weights(
    opacities: Tensor,  # [R, K] in (0, 1), each ray's Gaussians front to back
) -> Tensor:  # -> [R, K] in [0, 1), no gradient
    """``1 - prod_{j<k} (1 - a_j)``: how much of each Gaussian's ray its front neighbours block."""
    a = opacities.detach()
    clear = torch.cumprod(1.0 - a, dim=1)  # [R, K] transmittance behind Gaussian k
    return 1.0 - torch.cat([torch.ones_like(clear[:, :1]), clear[:, :-1]], dim=1)


def opacity_sparsity(
    opacities: list[Tensor],  # each [N_f] in (0, 1), one per frame; N_f = rays * K, K contiguous per ray
    form: SparsityForm = "l1",
    anchors_per_ray: int = 1,  # K, only read by "log_occluded"
) -> Tensor:  # -> scalar in [0, 1]
    """The sparsity penalty of the module docstring, averaged over all the frames' Gaussians."""
    if not opacities:
        raise ValueError("opacity_sparsity needs at least one frame's opacities")
    if form not in SPARSITY_FORMS:
        raise ValueError(f"opacity_sparsity: form must be one of {SPARSITY_FORMS}, got {form!r}")
    a = torch.cat([x.reshape(-1) for x in opacities])
    if form == "l1":
        return a.mean()
    per = torch.log1p(a / SPARSITY_TAU) / math.log1p(1.0 / SPARSITY_TAU)
    if form == "log":
        return per.mean()
    k = int(anchors_per_ray)
    if k < 2 or any(x.numel() % k for x in opacities):
        raise ValueError(
            f"opacity_sparsity: form 'log_occluded' needs K >= 2 anchors per ray and whole rays in every "
            f"frame (unpruned Gaussians), got K = {k} and frames of {[x.numel() for x in opacities]}"
        )
    weights = torch.cat([occlusion_weights(x.reshape(-1, k)).reshape(-1) for x in opacities])
    return (weights * per).mean()


def opacity_sparsity_reference(
    opacities: list[Tensor], form: SparsityForm = "l1", anchors_per_ray: int = 1
) -> Tensor:
    """Per-Gaussian loop version of :func:`opacity_sparsity` (for tests)."""
    total, count = opacities[0].sum() * 0.0, 0
    for frame in opacities:
        flat = frame.reshape(-1)
        for i, a in enumerate(flat):
            term = (
                a if form == "l1" else torch.log(1.0 + a / SPARSITY_TAU) / math.log(1.0 + 1.0 / SPARSITY_TAU)
            )
            if form == "log_occluded":
                clear = 1.0  # the transmittance of the Gaussians in front of this one on its ray
                for j in range(i - i % anchors_per_ray, i):
                    clear *= 1.0 - float(flat[j].detach())
                term = (1.0 - clear) * term
            total = total + term
            count += 1
    return total / count


def opacity_surface_loss_reference(
    means: Tensor, opacities: Tensor, labels: Tensor, mask: Tensor, grid: VoxelGridSpec
) -> tuple[Tensor, int]:
    """Per-Gaussian loop version of :func:`opacity_surface_loss` (for tests)."""
    total, count = opacities.sum() * 0.0, 0
    rotation, origin = np.asarray(grid.rotation), np.asarray(grid.origin)
    for mu, a in zip(means.detach().double().numpy(), opacities, strict=True):
        ijk = np.floor(((mu - origin) @ rotation) / grid.voxel_size).astype(int)
        if np.any(ijk < 0) or np.any(ijk >= np.asarray(grid.shape)):
            continue
        i, j, k = (int(v) for v in ijk)
        label = int(labels[i, j, k])
        if not bool(mask[i, j, k]) or label == IGNORE_INDEX:
            continue
        a = a.clamp(_EPS, 1.0 - _EPS)
        total = total - (torch.log(a) if label > 0 else torch.log(1.0 - a))
        count += 1
    return total, count
