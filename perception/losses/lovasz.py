"""Lovász-Softmax loss (Berman, Rannen Triki and Blaschko, CVPR 2018), a surrogate of the mean IoU.

For each class c present in the target, the errors ``e_i = |[y_i = c] - p_ic|`` are sorted in
decreasing order and weighted by the gradient of the Lovász extension of the Jaccard loss,
``J(k) - J(k - 1)`` with ``J(k) = 1 - |gt & pred_k| / |gt | pred_k|`` over the k largest errors.
The loss is the mean over present classes ("classes='present'" in the authors' code).
"""

from __future__ import annotations

import torch
from torch import Tensor

from perception.losses.focal import IGNORE_INDEX


def lovasz_grad(gt_sorted: Tensor) -> Tensor:  # [P] {0, 1} sorted by decreasing error -> [P]
    """Gradient of the Lovász extension w.r.t. the sorted errors (the authors' ``lovasz_grad``)."""
    gts = gt_sorted.sum()
    intersection = gts - gt_sorted.cumsum(0)
    union = gts + (1.0 - gt_sorted).cumsum(0)
    jaccard = 1.0 - intersection / union
    if gt_sorted.numel() > 1:
        jaccard[1:] = jaccard[1:] - jaccard[:-1]
    return jaccard


def lovasz_softmax(
    probs: Tensor,  # [P, C] class probabilities
    target: Tensor,  # [P] int class ids, IGNORE_INDEX ignored
) -> Tensor:  # -> [] scalar
    """Mean over the classes present in ``target`` of the Lovász hinge of their probability errors."""
    valid = target != IGNORE_INDEX
    p, y = probs[valid], target[valid].long()
    if y.numel() == 0:
        return probs.sum() * 0.0
    losses = []
    for c in torch.unique(y).tolist():
        fg = (y == c).to(p.dtype)
        errors = (fg - p[:, c]).abs()
        errors_sorted, perm = torch.sort(errors, descending=True)
        losses.append(torch.dot(errors_sorted, lovasz_grad(fg[perm])))
    return torch.stack(losses).mean()


def lovasz_softmax_reference(probs: Tensor, target: Tensor) -> Tensor:
    """Direct version: ``sum_k e_(k) (J({1..k}) - J({1..k-1}))`` with the Jaccard loss evaluated per prefix."""
    valid = target != IGNORE_INDEX
    p, y = probs[valid], target[valid].long()
    losses = []
    for c in sorted(set(y.tolist())):
        fg = y == c
        errors = (fg.to(p.dtype) - p[:, c]).abs()
        order = sorted(range(len(errors)), key=lambda i: -float(errors[i].detach()))
        total = errors.new_zeros(())
        prev = 0.0
        for k in range(1, len(order) + 1):
            chosen = set(order[:k])  # voxels "predicted wrong" in the k-th level set
            inter = sum(1 for i in range(len(fg)) if fg[i] and i not in chosen)
            union = int(fg.sum()) + sum(1 for i in chosen if not fg[i])
            jac = 1.0 - inter / union
            total = total + errors[order[k - 1]] * (jac - prev)
            prev = jac
        losses.append(total)
    return torch.stack(losses).mean()
