"""Focal loss on class probabilities with per-class weights (paper sec:loss, following EmbodiedOcc).

``FL = - w_y * alpha * (1 - p_y)^gamma * log(p_y)`` (Lin et al., 2017) with alpha = 0.25, gamma = 2,
averaged over the valid voxels. The splatting op outputs probabilities (not logits), so the loss
takes probabilities and clamps them away from 0 before the log.

Class weights from inverse log frequency, ENet's rule (Paszke et al., 2016),
``w_c = 1 / ln(1.02 + f_c)`` with ``f_c`` the class's share of the labelled voxels: rare classes
weigh up to ~50, the dominant empty class ~1.4.
"""

from __future__ import annotations

import torch
from torch import Tensor

IGNORE_INDEX: int = 255


def class_weights_from_frequencies(counts: Tensor, c: float = 1.02) -> Tensor:  # [C] -> [C]
    """ENet weights ``1 / ln(c + f)`` from per-class voxel counts (classes never seen get the largest weight)."""
    counts = torch.as_tensor(counts, dtype=torch.float64)
    if counts.ndim != 1 or (counts < 0).any():
        raise ValueError("class_weights_from_frequencies: counts must be a 1-D tensor of non-negative counts")
    total = counts.sum()
    if total <= 0:
        raise ValueError("class_weights_from_frequencies: counts sum to 0")
    return (1.0 / torch.log(c + counts / total)).float()


def focal_loss(
    probs: Tensor,  # [P, C] class probabilities of P voxels
    target: Tensor,  # [P] int class ids, IGNORE_INDEX ignored
    alpha: float = 0.25,
    gamma: float = 2.0,
    class_weights: Tensor | None = None,  # [C]
    eps: float = 1e-6,
) -> Tensor:  # -> [] scalar
    """Mean focal loss over the non-ignored voxels (0 when there are none)."""
    valid = target != IGNORE_INDEX
    if not bool(valid.any()):
        return probs.sum() * 0.0
    p, y = probs[valid], target[valid].long()
    p_true = p.gather(1, y[:, None]).squeeze(1).clamp(eps, 1.0)
    loss = -alpha * (1.0 - p_true).pow(gamma) * torch.log(p_true)
    if class_weights is not None:
        loss = loss * class_weights.to(p)[y]
    return loss.mean()


def focal_loss_reference(
    probs: Tensor,
    target: Tensor,
    alpha: float = 0.25,
    gamma: float = 2.0,
    class_weights: Tensor | None = None,
) -> Tensor:
    """Per-voxel loop version of :func:`focal_loss` (tests only)."""
    terms = []
    for i in range(target.shape[0]):
        y = int(target[i])
        if y == IGNORE_INDEX:
            continue
        p = probs[i, y].clamp(1e-6, 1.0)
        w = 1.0 if class_weights is None else float(class_weights[y])
        terms.append(-w * alpha * (1 - p) ** gamma * torch.log(p))
    return torch.stack(terms).mean() if terms else probs.sum() * 0.0
