"""A per-pixel class target for the Gaussians' semantics: each ray's anchors take the class its pixel sees.

The objective of paper eq. loss reaches a Gaussian's semantic logits only through the splatted
occupancy: a voxel's class mixture sums every Gaussian that reaches it, so a chair's few Gaussians
compete with the floor's and the wall's behind it, and the training scenes' own furniture stays at
the val figures (train 0-3 embodied mIoU 28.5 against val 31.1: benchmarks/results/perception.md,
fifteenth session). The rendered class image is exact and dense; this term, our addition and off by
default (``LossConfig.pixel_semantic_weight`` = 0), supervises the logits of the K Gaussians of
each 1/4-resolution ray with the class of the 4 x 4 pixel block the ray passes through:

    L_pix = mean over rays with a class of CE(softmax(s_k), c(ray)), over the K anchors k,

where ``c(ray)`` is the most frequent class 1..11 among the block's pixels (blocks that see no
class are left out). The anchors lie around the surface on the ray (sec:ray), so the class is the
one of the surface they sample.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from perception.losses.focal import IGNORE_INDEX


def block_classes(
    labels: Tensor,  # [B, H, W] int class ids, 0 = empty / no hit, 255 = unknown
    num_classes: int,  # classes with empty: 12 indoor
    factor: int = 4,
) -> Tensor:  # -> [B, H/f, W/f] long: the most frequent class 1..C-1 of each block, IGNORE_INDEX if none
    """The most frequent non-empty class of each ``factor x factor`` block (ties: the lower id)."""
    b, h, w = labels.shape
    if h % factor or w % factor:
        raise ValueError(f"block_classes: {h} x {w} is not divisible by factor {factor}")
    lab = labels.long()
    valid = (lab >= 1) & (lab < num_classes)
    onehot = F.one_hot(torch.where(valid, lab, torch.zeros_like(lab)), num_classes).float()  # [B, H, W, C]
    onehot[..., 0] = 0.0  # empty never wins
    counts = onehot.permute(0, 3, 1, 2).reshape(b, num_classes, h // factor, factor, w // factor, factor)
    counts = counts.sum(dim=(3, 5))  # [B, C, h, w]
    best = counts.argmax(dim=1)
    return torch.where(counts.amax(dim=1) > 0, best, torch.full_like(best, IGNORE_INDEX))


def block_classes_reference(labels: Tensor, num_classes: int, factor: int = 4) -> Tensor:
    """Per-block loop version of :func:`block_classes` (for tests)."""
    b, h, w = labels.shape
    out = torch.full((b, h // factor, w // factor), IGNORE_INDEX, dtype=torch.long)
    for i in range(b):
        for v in range(h // factor):
            for u in range(w // factor):
                block = (
                    labels[i, v * factor : (v + 1) * factor, u * factor : (u + 1) * factor].reshape(-1).long()
                )
                block = block[(block >= 1) & (block < num_classes)]
                if len(block):
                    out[i, v, u] = int(torch.bincount(block, minlength=num_classes).argmax())
    return out


def pixel_semantic_loss(
    semantics: Tensor,  # [B, h, w, K, C-1] logits over classes 1..C-1 of each ray's K Gaussians
    labels: Tensor,  # [B, H, W] int rendered class ids (H = f h)
) -> Tensor:  # -> [] mean cross-entropy over the rays with a class and their K anchors
    """``L_pix`` of the module docstring (0 with a gradient path when no ray sees a class)."""
    w, k, c1 = semantics.shape[2:]
    factor = labels.shape[-1] // w
    target = block_classes(labels, c1 + 1, factor)  # [B, h, w] ids 1..C-1 or IGNORE_INDEX
    valid = target != IGNORE_INDEX
    if not bool(valid.any()):
        return semantics.sum() * 0.0
    logits = semantics[valid]  # [P, K, C-1]
    tgt = (target[valid] - 1).unsqueeze(1).expand(-1, k)  # [P, K] class index among 1..C-1
    return F.cross_entropy(logits.reshape(-1, c1), tgt.reshape(-1))
