"""A small convolutional geometry prior trained from scratch with the occupancy model.

The paper's priors are large visual geometry models (VGGT, Depth-Anything-V2; sec:ray). The
environment needs one that runs at interactive rates on a CPU, so this backbone is a four-stage
residual CNN (1/2, 1/4, 1/8, 1/16) with a top-down feature pyramid back to 1/4 resolution, about a
million parameters; F is the 1/2-resolution stage and F^(1/4) the pyramid output. GroupNorm (not
BatchNorm) keeps training and inference numerically identical and works for batches of one frame.
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn

from perception.priors.base import DepthHead, GeometryPrior, PriorOutput


def _norm(channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(min(8, channels), channels)


class ConvNormAct(nn.Sequential):
    """3 x 3 convolution, GroupNorm, GELU."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1) -> None:
        super().__init__(nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False), _norm(c_out), nn.GELU())


class ResidualBlock(nn.Module):
    """Two 3 x 3 convolutions with a skip connection (He et al.'s basic block, GroupNorm)."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(channels, channels, 3, 1, 1, bias=False),
            _norm(channels),
            nn.GELU(),
            nn.Conv2d(channels, channels, 3, 1, 1, bias=False),
            _norm(channels),
        )
        self.act = nn.GELU()

    def forward(self, x: Tensor) -> Tensor:  # [B, C, h, w] -> same
        return self.act(x + self.body(x))


class BuiltinBackbone(nn.Module):
    """Residual CNN + feature pyramid: ``[B, 3, H, W]`` -> (F ``[B, w0, H/2, W/2]``, F^(1/4) ``[B, C, H/4, W/4]``)."""

    def __init__(
        self, widths: tuple[int, int, int, int], out_channels: int, blocks_per_stage: int = 2
    ) -> None:
        super().__init__()
        w0, w1, w2, w3 = widths
        self.stem = nn.Sequential(ConvNormAct(3, w0, stride=2), ConvNormAct(w0, w0))
        self.stage4 = nn.Sequential(
            ConvNormAct(w0, w1, 2), *[ResidualBlock(w1) for _ in range(blocks_per_stage)]
        )
        self.stage8 = nn.Sequential(
            ConvNormAct(w1, w2, 2), *[ResidualBlock(w2) for _ in range(blocks_per_stage)]
        )
        self.stage16 = nn.Sequential(
            ConvNormAct(w2, w3, 2), *[ResidualBlock(w3) for _ in range(blocks_per_stage)]
        )
        self.lateral4 = nn.Conv2d(w1, out_channels, 1)
        self.lateral8 = nn.Conv2d(w2, out_channels, 1)
        self.lateral16 = nn.Conv2d(w3, out_channels, 1)
        self.out = ConvNormAct(out_channels, out_channels)

    def forward(
        self,
        x: Tensor,  # [B, 3, H, W] normalised RGB
        quarter_extra: Tensor | None = None,  # [B, w1, H/4, W/4] added to the 1/4 stage's output
    ) -> tuple[Tensor, Tensor]:
        f2 = self.stem(x)
        c4 = self.stage4(f2)
        if quarter_extra is not None:  # before the deeper stages, so they see it too
            c4 = c4 + quarter_extra
        c8 = self.stage8(c4)
        c16 = self.stage16(c8)
        p8 = self.lateral8(c8) + F.interpolate(self.lateral16(c16), size=c8.shape[-2:], mode="nearest")
        p4 = self.lateral4(c4) + F.interpolate(p8, size=c4.shape[-2:], mode="nearest")
        return f2, self.out(p4)


class BuiltinPrior(GeometryPrior):
    """The built-in geometry prior: :class:`BuiltinBackbone` + MLP_depth.

    Args:
        widths: Stage widths at 1/2, 1/4, 1/8, 1/16 resolution.
        out_channels: C, channels of F^(1/4).
        d_max: Range bound of the depth head, metres.
    """

    def __init__(self, widths: tuple[int, int, int, int], out_channels: int, d_max: float) -> None:
        super().__init__()
        self.out_channels = int(out_channels)
        self.backbone = BuiltinBackbone(widths, out_channels)
        self.depth_head = DepthHead(out_channels, d_max)

    def forward(
        self,
        images: Tensor,  # [B, 3, H, W] RGB in [0, 1]
        intrinsics: Tensor,  # [B, 3, 3] pixels (unused: the prediction is image-only)
        depth: Tensor | None = None,  # [B, H, W] ignored
        quarter_extra: Tensor | None = None,  # [B, widths[1], H/4, W/4] added inside the backbone
    ) -> PriorOutput:
        self.check_images(images, "BuiltinPrior")
        f2, f4 = self.backbone(self.normalize_images(images), quarter_extra)
        d = self.depth_head(f4)
        return PriorOutput(
            features=f2,
            features_quarter=f4,
            depth=d,
            depth_valid=d.new_ones(d.shape).bool(),
            predicted_depth=d,
        )
