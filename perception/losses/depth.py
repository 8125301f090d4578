"""The depth loss on the predicted range along the ray: Huber (paper sec:loss, L_depth) or log L1.

Targets are sensor / rendered z-depth at full resolution; they are converted to range along the
unit ray and reduced to the 1/4-resolution pixel grid of the prediction by
:func:`perception.priors.sensor_depth.downsample_depth_to_range` (median of the valid pixels of each
4 x 4 block), and only cells with at least one valid pixel count (docs/architecture.md: "convert z-depth to
range before supervising it").
"""

from __future__ import annotations

import typing
from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor

from perception.priors.sensor_depth import downsample_depth_to_range

DepthLossForm = Literal["huber", "log_l1"]
DEPTH_LOSS_FORMS: tuple[str, ...] = typing.get_args(DepthLossForm)
_LOG_FLOOR_M = 0.05  # ranges below 5 cm are clamped before the log (the bound's sigmoid reaches ~0)


def depth_huber_loss(
    pred_range: Tensor,  # [B, T, h, w] predicted range along the ray, metres
    gt_depth: Tensor,  # [B, T, H, W] z-depth, metres, 0 = no hit
    intrinsics: Tensor,  # [B, T, 3, 3] pixels, full resolution
    delta: float = 1.0,
    reduce: str = "median",
    form: DepthLossForm = "huber",
) -> Tensor:  # -> [] scalar, 0 when no pixel is valid
    """Mean depth loss over the valid 1/4-resolution cells: Huber in metres, or L1 of the log range.

    ``form="log_l1"`` (our addition) is ``|log d - log d*|``: its minimiser is the median rather than
    the mean, and an error counts relative to the range, so the near floor weighs as much as the far
    wall (the Huber's quadratic part below ``delta`` pulls every range towards the mean one).
    """
    if form not in DEPTH_LOSS_FORMS:
        raise ValueError(f"depth_huber_loss: form must be one of {DEPTH_LOSS_FORMS}, got {form!r}")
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
    if form == "log_l1":
        return (
            (pred[valid].clamp(min=_LOG_FLOOR_M).log() - target[valid].clamp(min=_LOG_FLOOR_M).log())
            .abs()
            .mean()
        )
    return F.huber_loss(pred[valid], target[valid], delta=delta)


def depth_log_l1_reference(pred_range: Tensor, gt_depth: Tensor, intrinsics: Tensor) -> Tensor:
    """Per-cell loop version of ``depth_huber_loss(..., form="log_l1")`` (for tests; small inputs)."""
    b, t = pred_range.shape[:2]
    total, count = pred_range.new_zeros(()), 0
    for i in range(b):
        for j in range(t):
            target, valid = downsample_depth_to_range(gt_depth[i, j][None], intrinsics[i, j][None])
            for v, u in valid[0, 0].nonzero().tolist():
                p = torch.clamp(pred_range[i, j, v, u], min=_LOG_FLOOR_M)
                q = torch.clamp(target[0, 0, v, u], min=_LOG_FLOOR_M)
                total = total + (p.log() - q.log()).abs()
                count += 1
    return total / max(count, 1)
