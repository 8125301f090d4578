"""Huber loss on the predicted range along the ray (paper sec:loss, L_depth).

Targets are sensor / rendered z-depth at full resolution; they are converted to range along the
unit ray and reduced to the 1/4-resolution pixel grid of the prediction by
:func:`perception.priors.sensor_depth.downsample_depth_to_range` (median of the valid pixels of each
4 x 4 block), and only cells with at least one valid pixel count (docs/architecture.md: "convert z-depth to
range before supervising it").
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor

from perception.priors.sensor_depth import downsample_depth_to_range


def depth_huber_loss(
    pred_range: Tensor,  # [B, T, h, w] predicted range along the ray, metres
    gt_depth: Tensor,  # [B, T, H, W] z-depth, metres, 0 = no hit
    intrinsics: Tensor,  # [B, T, 3, 3] pixels, full resolution
    delta: float = 1.0,
    reduce: str = "median",
) -> Tensor:  # -> [] scalar, 0 when no pixel is valid
    """Mean Huber loss over the valid 1/4-resolution cells."""
    b, t, h, w = pred_range.shape
    if gt_depth.shape[:2] != (b, t) or gt_depth.shape[-2] != 4 * h or gt_depth.shape[-1] != 4 * w:
        raise ValueError(
            f"depth_huber_loss: gt_depth {list(gt_depth.shape)} must be [B, T, 4h, 4w] for prediction "
            f"{list(pred_range.shape)}"
        )
    target, valid = downsample_depth_to_range(
        gt_depth.flatten(0, 1).to(pred_range.dtype), intrinsics.flatten(0, 1).to(pred_range.dtype), 4, reduce
    )
    pred = pred_range.flatten(0, 1).unsqueeze(1)
    if not bool(valid.any()):
        return pred.sum() * 0.0
    return F.huber_loss(pred[valid], target[valid], delta=delta)
