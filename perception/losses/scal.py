"""Scene-class affinity losses geo_scal and sem_scal (MonoScene, Cao and de Charette, CVPR 2022).

MonoScene's ``geo_scal_loss`` / ``sem_scal_loss`` (``monoscene/loss/ssc_loss.py``) turn precision,
recall and specificity of soft predictions into binary cross-entropies against 1:

- geo_scal: occupied (any class but 0) vs empty, ``BCE(P) + BCE(R) + BCE(S)`` with
  ``P = sum(p_occ * y_occ) / sum(p_occ)``, ``R = sum(p_occ * y_occ) / sum(y_occ)``,
  ``S = sum((1 - p_occ) * (1 - y_occ)) / sum(1 - y_occ)``;
- sem_scal: the same three terms per class (all 12, empty included, as MonoScene loops over every
  class), averaged over the classes present in the target.

``BCE(x, 1) = -log(x)`` with x floored at 1e-12 (so <= 27.6 per term). MonoScene's softmax never
gives exactly 0, but splatted occupancy does (beyond every Gaussian's cut-off), and ``-log(0)`` would
be infinite with a NaN gradient.
A term whose denominator is 0 is skipped (MonoScene checks the same sums), so a perfect prediction
gives exactly 0. The inputs are probabilities (the splatting output), not logits.
"""

from __future__ import annotations

import torch
from torch import Tensor

from perception.losses.focal import IGNORE_INDEX

_BCE_FLOOR: float = 1e-12  # keeps -log finite with a finite gradient (torch's BCE backward uses the same eps)


def _bce_one(x: Tensor) -> Tensor:  # BCE(x, target=1) = -log(x), x in [0, 1]
    return -torch.log(x.clamp(_BCE_FLOOR, 1.0))


def geo_scal_loss(probs: Tensor, target: Tensor) -> Tensor:  # probs [P, C], target [P] -> []
    """Geometry scene-class affinity loss (MonoScene); class 0 is empty."""
    valid = target != IGNORE_INDEX
    p_occ = 1.0 - probs[valid][:, 0]
    y_occ = (target[valid] != 0).to(probs.dtype)
    loss = probs.sum() * 0.0
    inter = (p_occ * y_occ).sum()
    if p_occ.sum() > 0:
        loss = loss + _bce_one(inter / p_occ.sum())
    if y_occ.sum() > 0:
        loss = loss + _bce_one(inter / y_occ.sum())
    if (1 - y_occ).sum() > 0:
        loss = loss + _bce_one(((1 - p_occ) * (1 - y_occ)).sum() / (1 - y_occ).sum())
    return loss


def sem_scal_loss(probs: Tensor, target: Tensor) -> Tensor:  # probs [P, C], target [P] -> []
    """Semantic scene-class affinity loss (MonoScene), vectorised over classes."""
    valid = target != IGNORE_INDEX
    p = probs[valid]  # [P', C]
    y = torch.nn.functional.one_hot(target[valid].long(), probs.shape[1]).to(probs.dtype)  # [P', C]
    present = y.sum(0) > 0
    if not bool(present.any()):
        return probs.sum() * 0.0
    inter = (p * y).sum(0)
    p_sum, y_sum, neg_sum = p.sum(0), y.sum(0), (1 - y).sum(0)
    spec_num = ((1 - p) * (1 - y)).sum(0)
    one = torch.ones_like(inter)

    def ratio(num: Tensor, den: Tensor) -> Tensor:  # 1 (a zero loss) for absent classes and 0 denominators
        return torch.where(present & (den > 0), num / den.clamp_min(1e-12), one)

    per_class = (
        _bce_one(ratio(inter, p_sum)) + _bce_one(ratio(inter, y_sum)) + _bce_one(ratio(spec_num, neg_sum))
    )
    return per_class[present].mean()


def sem_scal_loss_reference(probs: Tensor, target: Tensor) -> Tensor:
    """MonoScene's per-class loop, on probabilities (tests only)."""
    mask = target != IGNORE_INDEX
    loss, count = probs.new_zeros(()), 0
    for i in range(probs.shape[1]):
        p = probs[mask][:, i]
        completion = (target[mask] == i).to(probs.dtype)
        if completion.sum() > 0:
            count += 1
            nominator = (p * completion).sum()
            loss_class = probs.new_zeros(())
            if p.sum() > 0:
                loss_class = loss_class + _bce_one(nominator / p.sum())
            loss_class = loss_class + _bce_one(nominator / completion.sum())
            if (1 - completion).sum() > 0:
                loss_class = loss_class + _bce_one(
                    ((1 - p) * (1 - completion)).sum() / (1 - completion).sum()
                )
            loss = loss + loss_class
    return loss / max(count, 1)


def geo_scal_loss_reference(probs: Tensor, target: Tensor) -> Tensor:
    """Per-voxel loop version of :func:`geo_scal_loss` (tests only)."""
    inter = p_occ_sum = y_occ_sum = spec_num = neg_sum = 0.0
    for i in range(target.shape[0]):
        if int(target[i]) == IGNORE_INDEX:
            continue
        p_occ, y_occ = 1.0 - float(probs[i, 0].detach()), float(int(target[i]) != 0)
        inter += p_occ * y_occ
        p_occ_sum += p_occ
        y_occ_sum += y_occ
        spec_num += (1 - p_occ) * (1 - y_occ)
        neg_sum += 1 - y_occ
    loss = 0.0
    for num, den in ((inter, p_occ_sum), (inter, y_occ_sum), (spec_num, neg_sum)):
        if den > 0:
            loss += float(_bce_one(torch.tensor(num / den, dtype=torch.float64)))
    return torch.tensor(loss, dtype=probs.dtype)
