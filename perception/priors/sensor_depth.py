"""The RGB-D geometry prior: measured depth replaces the predicted one; features still come from the image.

Sensor (rendered) depth is z-depth at full resolution with 0 = no hit. It becomes the prior's
1/4-resolution range in two steps (:func:`downsample_depth_to_range`):

1. each 4 x 4 block of valid z-depths is reduced to one value: the median (default; robust to the
   mixed foreground / background pixels at depth edges, it picks an actual measured value - the
   lower median for even counts) or the minimum (the nearest surface in the block);
2. that z-depth is converted to the range along the unit ray through the block's centre, which is
   the 1/4-resolution pixel centre, so ``d * r`` lands at the measured z on the anchor's own ray.

Blocks with no valid pixel keep the predicted depth (``depth_valid`` is False there). The same
function produces the depth targets of the Huber loss (perception/losses).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from perception.priors.base import PriorOutput
from perception.priors.builtin import BuiltinPrior
from perception.priors.rays import camera_rays, scale_intrinsics


def downsample_depth_to_range(
    depth: Tensor,  # [B, H, W] z-depth, metres, 0 = no hit
    intrinsics: Tensor,  # [B, 3, 3] pixels, full resolution
    factor: int = 4,
    reduce: str = "median",
) -> tuple[Tensor, Tensor]:  # -> (range [B, 1, H/f, W/f] metres, valid [B, 1, H/f, W/f] bool)
    """Reduce z-depth over ``factor x factor`` blocks and convert it to range along the block's ray.

    Args:
        depth: Full-resolution z-depth; non-positive and non-finite values are invalid.
        intrinsics: The full-resolution intrinsics.
        factor: Block size (4 for F^(1/4)).
        reduce: "median" or "min" of the valid z-depths in a block.

    Returns:
        The range (0 where invalid) and the validity mask.
    """
    if depth.ndim != 3:
        raise ValueError(f"downsample_depth_to_range: depth must be [B, H, W], got {list(depth.shape)}")
    b, h, w = depth.shape
    if h % factor or w % factor:
        raise ValueError(f"downsample_depth_to_range: {h} x {w} is not divisible by factor {factor}")
    if reduce not in ("median", "min"):
        raise ValueError(f"downsample_depth_to_range: reduce must be 'median' or 'min', got {reduce!r}")
    hq, wq = h // factor, w // factor
    blocks = (
        depth.reshape(b, hq, factor, wq, factor).permute(0, 1, 3, 2, 4).reshape(b, hq, wq, factor * factor)
    )
    valid_px = torch.isfinite(blocks) & (blocks > 0)
    if reduce == "median":
        z = torch.nanmedian(
            torch.where(valid_px, blocks, torch.full_like(blocks, float("nan"))), dim=-1
        ).values
    else:
        z = torch.where(valid_px, blocks, torch.full_like(blocks, float("inf"))).amin(dim=-1)
    valid = valid_px.any(dim=-1)
    z = torch.where(valid, z, torch.zeros_like(z))
    rays_z1 = camera_rays(
        scale_intrinsics(intrinsics, 1.0 / factor), hq, wq, normalize=False
    )  # [B, hq, wq, 3]
    rng = z * rays_z1.norm(dim=-1)
    return rng.unsqueeze(1), valid.unsqueeze(1)


def downsample_depth_to_range_reference(
    depth: Tensor, intrinsics: Tensor, factor: int = 4, reduce: str = "median"
) -> tuple[Tensor, Tensor]:
    """Slow per-block loop version of :func:`downsample_depth_to_range` (for tests)."""
    b, h, w = depth.shape
    hq, wq = h // factor, w // factor
    rng = torch.zeros(b, 1, hq, wq, dtype=depth.dtype)
    valid = torch.zeros(b, 1, hq, wq, dtype=torch.bool)
    for i in range(b):
        fx, fy = float(intrinsics[i, 0, 0]) / factor, float(intrinsics[i, 1, 1]) / factor
        cx, cy = float(intrinsics[i, 0, 2]) / factor, float(intrinsics[i, 1, 2]) / factor
        for v in range(hq):
            for u in range(wq):
                block = depth[i, v * factor : (v + 1) * factor, u * factor : (u + 1) * factor].reshape(-1)
                vals = block[torch.isfinite(block) & (block > 0)]
                if len(vals) == 0:
                    continue
                z = (
                    float(vals.sort().values[(len(vals) - 1) // 2])
                    if reduce == "median"
                    else float(vals.min())
                )
                x, y = (u + 0.5 - cx) / fx, (v + 0.5 - cy) / fy
                rng[i, 0, v, u] = z * (x * x + y * y + 1.0) ** 0.5
                valid[i, 0, v, u] = True
    return rng, valid


class SensorDepthPrior(BuiltinPrior):
    """Built-in backbone features, measured depth (RGB-D input).

    The backbone's own depth head still runs (and is supervised by the depth loss); its prediction
    fills the 1/4-resolution cells where the sensor returned nothing.
    """

    def __init__(
        self, widths: tuple[int, int, int, int], out_channels: int, d_max: float, reduce: str = "median"
    ) -> None:
        super().__init__(widths, out_channels, d_max)
        self.reduce = reduce
        self.d_max = float(d_max)

    def forward(
        self,
        images: Tensor,  # [B, 3, H, W] RGB in [0, 1]
        intrinsics: Tensor,  # [B, 3, 3] pixels, full resolution
        depth: Tensor | None = None,  # [B, H, W] z-depth metres, 0 = no hit
        quarter_extra: Tensor | None = None,  # [B, widths[1], H/4, W/4] added inside the backbone
    ) -> PriorOutput:
        if depth is None:
            raise ValueError(
                "SensorDepthPrior needs depth [B, H, W] (z-depth, metres); pass depth= to the model"
            )
        if depth.shape[0] != images.shape[0] or depth.shape[-2:] != images.shape[-2:]:
            raise ValueError(
                f"SensorDepthPrior: depth {list(depth.shape)} does not match images {list(images.shape)}"
            )
        out = super().forward(images, intrinsics, quarter_extra=quarter_extra)
        rng, valid = downsample_depth_to_range(
            depth.to(images.dtype), intrinsics.to(images.dtype), 4, self.reduce
        )
        if rng.shape[-2:] != out.depth.shape[-2:]:
            rng = F.interpolate(rng, size=out.depth.shape[-2:], mode="nearest")
            valid = F.interpolate(valid.float(), size=out.depth.shape[-2:], mode="nearest").bool()
        measured = rng.clamp(max=self.d_max)
        out.depth = torch.where(valid, measured, out.depth)
        out.depth_valid = valid
        return out
