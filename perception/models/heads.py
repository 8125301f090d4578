"""Per-anchor MLP heads: MLP_gs (Gaussian attributes, sec:ray) and MLP_off (3D residual, sec:oara).

Activations follow docs/architecture.md §3 "Model defaults": scale ``0.01 + 0.07 * sigmoid`` (metres, standard
deviations), rotation a normalised quaternion (w, x, y, z), opacity sigmoid, 11 semantic logits
(classes 1..11; class 0 "empty" comes from low occupancy in the splatting).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from perception.gaussians import NUM_SEMANTIC_CLASSES, normalize


class AnchorMLP(nn.Module):
    """A one-hidden-layer MLP applied to every anchor query ``q_k = f + E_k`` (sec:ray, sec:oara).

    The first layer is linear, so ``W1 (f + E_k) + b1 = (W1 f + b1) + W1 E_k``: it runs once per
    pixel and once per sampling index and is broadcast over the K anchors, instead of once per
    anchor; only the activation and the output layer run per anchor. :meth:`forward_queries` is
    the direct form on materialised queries (the reference the tests compare against).
    """

    def __init__(self, channels: int, hidden: int, c_out: int) -> None:
        super().__init__()
        self.inp = nn.Linear(channels, hidden)
        self.act = (
            nn.ReLU()
        )  # per-anchor activation: ReLU is the cheapest on a CPU (K x more calls than per pixel)
        self.out = nn.Linear(hidden, c_out)

    def forward(self, features: Tensor, embedding: Tensor) -> Tensor:  # [..., C], [K, C] -> [..., K, c_out]
        h = self.inp(features).unsqueeze(-2) + embedding @ self.inp.weight.T
        return self.out(self.act(h))

    def forward_queries(self, queries: Tensor) -> Tensor:  # [..., K, C] -> [..., K, c_out]
        return self.out(self.act(self.inp(queries)))


@dataclass
class GaussianAttributes:
    """MLP_gs outputs for a batch of anchors (leading dims ``...``).

    Attributes:
        scales: ``[..., 3]`` standard deviations, metres, in (scale_min, scale_min + scale_range).
        rotations: ``[..., 4]`` unit quaternions (w, x, y, z), Gaussian-to-camera.
        opacities: ``[...]`` in (0, 1).
        semantics: ``[..., 11]`` logits over classes 1..11.
    """

    scales: Tensor
    rotations: Tensor
    opacities: Tensor
    semantics: Tensor


class GaussianHead(nn.Module):
    """MLP_gs: anchor queries (pixel features ``[..., C]`` + embedding ``[K, C]``) -> :class:`GaussianAttributes`."""

    def __init__(
        self,
        channels: int,
        hidden: int,
        scale_min: float,
        scale_range: float,
        num_semantic: int = NUM_SEMANTIC_CLASSES,
    ) -> None:
        super().__init__()
        self.scale_min, self.scale_range = float(scale_min), float(scale_range)
        self.num_semantic = int(num_semantic)  # logits over classes 1..S (11 indoor, 16 outdoor)
        self.mlp = AnchorMLP(channels, hidden, 3 + 4 + 1 + self.num_semantic)
        with torch.no_grad():  # start as identity rotations, mid-size Gaussians, opacity ~0.5
            last = self.mlp.out
            last.weight[3:7].mul_(0.1)
            last.bias.zero_()
            last.bias[3] = 1.0

    def forward(self, features: Tensor, embedding: Tensor) -> GaussianAttributes:  # [..., C], [K, C]
        return self.activate(self.mlp(features, embedding))

    def activate(self, out: Tensor) -> GaussianAttributes:  # [..., 8 + S] raw outputs (19 indoor)
        s, q, a, c = out.split([3, 4, 1, self.num_semantic], dim=-1)
        return GaussianAttributes(
            scales=self.scale_min + self.scale_range * torch.sigmoid(s),
            rotations=normalize(q),
            opacities=torch.sigmoid(a).squeeze(-1),
            semantics=c,
        )


class OffsetHead(nn.Module):
    """MLP_off: anchor queries (``[..., C]`` + ``[K, C]``) -> bounded residual ``max_offset * tanh`` ``[..., 3]`` (sec:oara).

    The residual is expressed in the camera frame (the queries are image features); the model
    rotates it to the world frame with the Gaussian. The last layer starts small so the refined
    centres begin at the ray anchors (geometry-guided initialisation, sec:oara).
    """

    def __init__(self, channels: int, hidden: int, max_offset: float) -> None:
        super().__init__()
        self.max_offset = float(max_offset)
        self.mlp = AnchorMLP(channels, hidden, 3)
        with torch.no_grad():
            self.mlp.out.weight.mul_(0.1)
            self.mlp.out.bias.zero_()

    @torch.no_grad()
    def start_as_identity_(self) -> None:
        """Zero the last layer: every residual is exactly 0 (the centres are the ray anchors)."""
        self.mlp.out.weight.zero_()
        self.mlp.out.bias.zero_()

    def forward(
        self, features: Tensor, embedding: Tensor
    ) -> Tensor:  # [..., C], [K, C] -> [..., K, 3] metres
        return self.max_offset * torch.tanh(self.mlp(features, embedding))
