"""One surround step through GPOcc++ and its Gaussians splatted on the ego grid.

The six synchronised views of a step go through the model as one ``[B, V]`` batch: the prior per
view, then Ray-Conditioned Multi-Image Fusion over all ``V`` views at once (paper sec:ccmif, the
multi-view setting) and, in temporal mode, over the cached past steps; the Gaussians of all views
are merged in the world frame and splatted once on the step's ego grid (GaussianFormer-2's
superposition, sec:gs2occ). Streaming a clip step by step with the cache is the paper's temporal
setting; the loss is the last step's.

:data:`FusionUse` selects what the fusion sees at inference, for the ablation of one checkpoint:

- ``"full"``: the views of the step and the cached past steps (the trained model's own setting);
- ``"multiview"``: the views of the step only (no temporal cache);
- ``"per_view"``: each view alone (no cross-view and no temporal attention): multi-view fusion off.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import torch
from torch import Tensor

from gpocc_env.core.grid import VoxelGridSpec
from perception.gaussians import Gaussians
from perception.models import GPOccModel
from perception.models.gpocc import GPOccOutput
from perception.splatting import gaussians_to_occupancy

FusionUse = Literal["full", "multiview", "per_view"]
FUSION_USES: tuple[str, ...] = ("full", "multiview", "per_view")


def surround_outputs(
    model: GPOccModel,
    images: Tensor,  # [B, V, 3, H, W] the V views of one step, RGB in [0, 1]
    intrinsics: Tensor,  # [B, V, 3, 3] pixels
    cam_to_world: Tensor,  # [B, V, 4, 4] OpenCV camera to world
    depth: Tensor | None = None,  # [B, V, H, W] z-depth (sensor-depth prior only)
    fusion: FusionUse = "full",
) -> GPOccOutput:
    """The model's outputs for one step (``"full"`` streams: it reads and extends the model's cache)."""
    if fusion not in FUSION_USES:
        raise ValueError(f"surround_outputs: fusion must be one of {FUSION_USES}, got {fusion!r}")
    if fusion == "full" or model.fusion is None:
        return model.stream_step(images, intrinsics, cam_to_world, depth)
    v = images.shape[1]
    if fusion == "multiview" or model.fusion.mode == "multiview":
        step_ids = torch.zeros(v, dtype=torch.long)  # one step: every view sees every view
    else:  # steps window apart: the temporal mask lets each view see itself only
        step_ids = torch.arange(v, dtype=torch.long) * model.fusion.window
    return model(images, intrinsics, cam_to_world, depth, step_ids=step_ids)


def merged_gaussians(out: GPOccOutput) -> list[Gaussians]:
    """``[B]`` world-frame Gaussians of all the step's views together."""
    return [Gaussians.cat(row) for row in out.gaussians_world]


def splat_ego(
    model: GPOccModel, gaussians: Sequence[Gaussians], grids: Sequence[VoxelGridSpec]
) -> Tensor:  # -> [B, X, Y, Z, C] class probabilities, class 0 = empty
    """Each item's Gaussians on its ego grid (:func:`perception.splatting.gaussians_to_occupancy`)."""
    return torch.stack(
        [
            gaussians_to_occupancy(g, grid, model.config.splat)
            for g, grid in zip(gaussians, grids, strict=True)
        ]
    )


def stream_clip(
    model: GPOccModel,
    batch: dict[str, Tensor],  # images [B, T, V, 3, H, W], intrinsics, cam_to_world [B, T, V, ...], depth
    grids: Sequence[VoxelGridSpec],  # [B] ego grid of each item's last step
) -> tuple[Tensor, GPOccOutput]:  # -> probabilities [B, X, Y, Z, C], the last step's outputs
    """A clip in training: steps ``0 .. T-2`` stream without gradients, the last one with them."""
    t = batch["images"].shape[1]
    keys = ("images", "intrinsics", "cam_to_world")
    model.reset_stream()
    try:
        with torch.no_grad():  # history: fusion keys / values cached, no gradients (paper, stage 2)
            for i in range(t - 1):
                model.stream_step(*(batch[k][:, i] for k in keys))
        out = model.stream_step(*(batch[k][:, t - 1] for k in keys))
    finally:
        model.reset_stream()
    return splat_ego(model, merged_gaussians(out), grids), out
