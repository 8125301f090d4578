"""Ray-based volumetric sampling (paper sec:ray).

For every 1/4-resolution pixel (u, v) with unit ray r and predicted range d, K anchors are placed
along the ray behind the visible surface::

    x_(u,v,k) = (d_(u,v) + delta_(u,v,k)) * r_(u,v),
    {delta_(u,v,k)}_k = linspace(0, 1, K) * scale(F^(1/4)_(u,v))          (eq. learnable_scale)

``scale()`` is a small per-pixel MLP bounded as ``ray_extent_max * sigmoid``. A learnable
sampling-index embedding E [K, C] is added to F^(1/4) by broadcast to give the anchor queries.
With K = 1 only the surface point remains (the "without volumetric ray sampling" ablation).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn


class RayExtentPredictor(nn.Module):
    """scale(F^(1/4)): the ray extent in metres, in (0, bound) (eq. learnable_scale)."""

    def __init__(self, channels: int, hidden: int, bound: float, initial_extent: float = 0.3) -> None:
        super().__init__()
        self.bound = float(bound)
        self.mlp = nn.Sequential(nn.Linear(channels, hidden), nn.GELU(), nn.Linear(hidden, 1))
        p = min(max(initial_extent / self.bound, 1e-3), 1 - 1e-3)
        nn.init.constant_(self.mlp[-1].bias, math.log(p / (1 - p)))

    def forward(self, features: Tensor) -> Tensor:  # [..., C] -> [...] metres
        return self.bound * torch.sigmoid(self.mlp(features)).squeeze(-1)


class RaySampler(nn.Module):
    """Anchors along the camera rays plus the K x C sampling-index embedding.

    Args:
        channels: C, the feature width.
        num_anchors: K.
        hidden: Hidden width of scale().
        ray_extent_max: Bound of scale(), metres.
    """

    def __init__(self, channels: int, num_anchors: int, hidden: int, ray_extent_max: float) -> None:
        super().__init__()
        self.num_anchors = int(num_anchors)
        self.extent = RayExtentPredictor(channels, hidden, ray_extent_max)
        self.embedding = nn.Parameter(torch.randn(num_anchors, channels) * 0.02)  # E [K, C]
        self.register_buffer("steps", torch.linspace(0.0, 1.0, num_anchors), persistent=False)  # [K]

    def anchors(
        self,
        depth: Tensor,  # [..., h, w] range along the ray, metres
        rays: Tensor,  # [..., h, w, 3] unit rays, camera frame
        features: Tensor,  # [..., h, w, C] F^(1/4) (or the fused features) channels-last
    ) -> tuple[Tensor, Tensor]:  # -> (anchors [..., h, w, K, 3] camera, extent [..., h, w] metres)
        """The ray anchors ``(d + linspace(0, 1, K) * scale(F)) * r`` in the camera frame."""
        extent = self.extent(features)
        ranges = depth.unsqueeze(-1) + self.steps * extent.unsqueeze(-1)  # [..., h, w, K]
        return ranges.unsqueeze(-1) * rays.unsqueeze(-2), extent

    def queries(self, features: Tensor) -> Tensor:  # [..., h, w, C] -> [..., h, w, K, C]
        """Anchor queries ``F^(1/4) (+) E`` by broadcast addition, materialised.

        The heads take ``(features, embedding)`` and broadcast internally (cheaper, same result);
        this explicit form is their reference.
        """
        return features.unsqueeze(-2) + self.embedding
