"""The geometry-prior interface (the paper's GP, sec:ray): image -> features and depth along the ray.

``F = GP(I)``, ``F^(1/4) = DownSample(F)``, ``d = MLP_depth(F^(1/4))``. ``d`` is the range along the
unit camera ray (``x_surf = d * r``), bounded as ``d_max * sigmoid``; sensor depth, when it replaces
the prediction, is converted from z-depth to that range first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor, nn

# ImageNet statistics: both the built-in backbone and Depth-Anything see normalised RGB.
IMAGENET_MEAN: tuple[float, float, float] = (0.485, 0.456, 0.406)
IMAGENET_STD: tuple[float, float, float] = (0.229, 0.224, 0.225)


@dataclass
class PriorOutput:
    """What a geometry prior returns for a batch of ``B`` images of ``H x W``.

    Attributes:
        features: ``[B, C_f, H', W']`` the prior's feature map F (H' = H or a lower resolution).
        features_quarter: ``[B, C, H/4, W/4]`` F^(1/4), the tokens of fusion and the anchor queries.
        depth: ``[B, 1, H/4, W/4]`` range along the unit ray, metres, in (0, d_max).
        depth_valid: ``[B, 1, H/4, W/4]`` bool: where ``depth`` comes from a measurement (sensor
            prior) or True everywhere for a predicted depth.
        predicted_depth: ``[B, 1, H/4, W/4]`` MLP_depth's own prediction (equal to ``depth`` unless a
            measurement replaced it); the depth loss supervises this one.
        auxiliary_depth: ``[B, 1, H/4, W/4]`` a second range that stage 0 supervises beside it (the
            ``"mono_depth"`` prior's floor contact, ``perception/priors/floor_contact.py``), or None.
    """

    features: Tensor
    features_quarter: Tensor
    depth: Tensor
    depth_valid: Tensor
    predicted_depth: Tensor
    auxiliary_depth: Tensor | None = None


class DepthHead(nn.Module):
    """MLP_depth: per-pixel 1 x 1 MLP on F^(1/4) -> range ``d_max * sigmoid`` (sec:ray)."""

    def __init__(self, channels: int, d_max: float, initial_depth: float = 2.5) -> None:
        super().__init__()
        self.d_max = float(d_max)
        self.mlp = nn.Sequential(nn.Conv2d(channels, channels, 1), nn.GELU(), nn.Conv2d(channels, 1, 1))
        # Start near a typical indoor range rather than d_max / 2, so early anchors land in the grid.
        p = min(max(initial_depth / self.d_max, 1e-3), 1 - 1e-3)
        nn.init.constant_(self.mlp[-1].bias, math.log(p / (1 - p)))

    def forward(self, features_quarter: Tensor) -> Tensor:  # [B, C, h, w] -> [B, 1, h, w] metres
        return self.d_max * torch.sigmoid(self.mlp(features_quarter))


class GeometryPrior(nn.Module):
    """Base class of the priors: ``forward(images, intrinsics, depth) -> PriorOutput``."""

    #: Channels C of ``features_quarter``.
    out_channels: int
    #: Whether ``forward`` needs ``cam_to_world=`` (``[B, 4, 4]``): priors that read the pose (gravity, height).
    uses_pose: bool = False

    def normalize_images(self, images: Tensor) -> Tensor:  # [B, 3, H, W] in [0, 1] -> normalised
        mean = torch.tensor(IMAGENET_MEAN, device=images.device, dtype=images.dtype).view(1, 3, 1, 1)
        std = torch.tensor(IMAGENET_STD, device=images.device, dtype=images.dtype).view(1, 3, 1, 1)
        return (images - mean) / std

    @staticmethod
    def check_images(images: Tensor, name: str) -> None:
        """Raise a clear error unless ``images`` is ``[B, 3, H, W]`` float with H, W multiples of 4."""
        if images.ndim != 4 or images.shape[1] != 3:
            raise ValueError(f"{name}: images must be [B, 3, H, W], got {list(images.shape)}")
        if not images.is_floating_point():
            raise ValueError(f"{name}: images must be float in [0, 1], got {images.dtype}")
        h, w = images.shape[-2:]
        if h % 4 or w % 4:
            raise ValueError(f"{name}: image height and width must be multiples of 4, got {h} x {w}")

    def forward(
        self,
        images: Tensor,  # [B, 3, H, W] RGB in [0, 1]
        intrinsics: Tensor,  # [B, 3, 3] pixels, full resolution
        depth: Tensor | None = None,  # [B, H, W] z-depth metres (0 = none); only the sensor prior uses it
    ) -> PriorOutput:
        raise NotImplementedError
