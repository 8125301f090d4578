"""A features extractor for the exploration env's ``Dict`` observations (SB3 ``MultiInputPolicy``).

Three branches, concatenated then projected:

- images: ``rgb`` (/255 by SB3) and ``depth`` (/zfar here) of each camera stacked channel-wise, a
  Nature-style CNN (8x8/4, 4x4/2, 3x3/1) for 64..128 px, smaller kernels below 64 px;
- map: the egocentric top-down map (``[C, S, S]``, agent at the centre facing row 0), the same CNN;
- vector: ``pose`` as ``(x/10, y/10, sin yaw, cos yaw, pitch)`` and ``coverage``, a one-layer MLP.

Any branch whose keys are absent from the space is skipped; ``occupancy`` (a 3D class grid) is not used.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from gpocc_env.core.config import StrictConfig, is_int

POSE_SCALE_M = 10.0  # metres -> O(1) inputs; rooms here are at most ~20 m across


@dataclass(frozen=True)
class FeaturesConfig(StrictConfig):
    """Widths of the extractor's branches.

    Attributes:
        image_dim: Output width of the image CNN.
        map_dim: Output width of the map CNN.
        vector_dim: Output width of the pose / coverage MLP.
        features_dim: Width of the final projection (what the policy and value heads see).
    """

    image_dim: int = 128
    map_dim: int = 128
    vector_dim: int = 32
    features_dim: int = 256

    def __post_init__(self) -> None:
        for name in ("image_dim", "map_dim", "vector_dim", "features_dim"):
            v = getattr(self, name)
            if not (is_int(v) and v > 0):
                raise ValueError(f"FeaturesConfig.{name} must be a positive int, got {v!r}")


def _channels_first(shape: tuple[int, ...]) -> bool:
    """Whether a 3D image shape is ``[C, H, W]`` (SB3 transposes uint8 images; float depth stays ``[H, W, 1]``)."""
    return shape[0] < shape[-1]


def _to_chw(x: torch.Tensor, channels_first: bool) -> torch.Tensor:  # x: [B, C, H, W] or [B, H, W, C]
    return x if channels_first else x.permute(0, 3, 1, 2)


def conv_trunk(in_channels: int, side: int = 64) -> nn.Sequential:
    """The Nature-CNN trunk (Mnih et al. 2015) ending in a flatten; smaller kernels below 64 px.

    Args:
        in_channels: Input channels.
        side: The smaller image side, pixels (the Nature kernels need at least 36).
    """
    if side < 64:  # 5x5/2, 3x3/2, 3x3/1 padded: 32 px -> 14 -> 6 -> 6; 16 px -> 6 -> 2 -> 2
        return nn.Sequential(
            nn.Conv2d(in_channels, 32, 5, stride=2),
            nn.ReLU(),
            nn.Conv2d(32, 64, 3, stride=2),
            nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=1, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
    return nn.Sequential(
        nn.Conv2d(in_channels, 32, 8, stride=4),
        nn.ReLU(),
        nn.Conv2d(32, 64, 4, stride=2),
        nn.ReLU(),
        nn.Conv2d(64, 64, 3, stride=1),
        nn.ReLU(),
        nn.Flatten(),
    )


class ExploreFeaturesExtractor(BaseFeaturesExtractor):
    """CNN on images, CNN on the map, MLP on pose and coverage (see the module docstring).

    Args:
        observation_space: The (SB3-preprocessed) ``Dict`` space of the env.
        config: Branch widths.
    """

    def __init__(self, observation_space: gym.spaces.Dict, config: FeaturesConfig | None = None) -> None:
        config = config or FeaturesConfig()
        super().__init__(observation_space, features_dim=config.features_dim)
        spaces = observation_space.spaces
        self.image_keys = sorted(k for k in spaces if k.startswith(("rgb", "depth")))
        self.depth_scale = {
            k: float(np.max(spaces[k].high)) or 1.0 for k in self.image_keys if k.startswith("depth")
        }
        self.image_layout = {k: _channels_first(spaces[k].shape) for k in self.image_keys}
        self.has_map = "map" in spaces
        self.vector_keys = [k for k in ("pose", "coverage") if k in spaces]
        if not (self.image_keys or self.has_map or self.vector_keys):
            raise ValueError(
                f"ExploreFeaturesExtractor: the observation space has none of rgb / depth / map / pose / coverage "
                f"(keys: {sorted(spaces)})"
            )
        widths = 0
        if self.image_keys:
            in_ch = sum(
                spaces[k].shape[0] if self.image_layout[k] else spaces[k].shape[-1] for k in self.image_keys
            )
            first = spaces[self.image_keys[0]].shape
            side = min(first[1:]) if self.image_layout[self.image_keys[0]] else min(first[:2])
            self.image_cnn = conv_trunk(in_ch, side)
            self.image_head = nn.Sequential(nn.LazyLinear(config.image_dim), nn.ReLU())
            widths += config.image_dim
        if self.has_map:
            self.map_cnn = conv_trunk(spaces["map"].shape[0], min(spaces["map"].shape[1:]))
            self.map_head = nn.Sequential(nn.LazyLinear(config.map_dim), nn.ReLU())
            widths += config.map_dim
        if self.vector_keys:
            n_in = (5 if "pose" in spaces else 0) + (1 if "coverage" in spaces else 0)
            self.vector_mlp = nn.Sequential(nn.Linear(n_in, config.vector_dim), nn.ReLU())
            widths += config.vector_dim
        self.project = nn.Sequential(nn.Linear(widths, config.features_dim), nn.ReLU())
        # Materialise the lazy layers now so that SB3's optimizer sees every parameter.
        with torch.no_grad():
            self.forward({k: torch.zeros((1, *s.shape)) for k, s in spaces.items()})

    def _images(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        parts = []
        for k in self.image_keys:
            x = _to_chw(obs[k].float(), self.image_layout[k])
            if k in self.depth_scale:
                x = x / self.depth_scale[k]
            parts.append(x)
        return torch.cat(parts, dim=1)  # [B, C_total, H, W]

    def _vector(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        parts = []
        if "pose" in obs:
            pose = obs["pose"].float()  # [B, 4] x, y (m), yaw, pitch (rad)
            parts += [
                pose[:, :2] / POSE_SCALE_M,
                torch.sin(pose[:, 2:3]),
                torch.cos(pose[:, 2:3]),
                pose[:, 3:4],
            ]
        if "coverage" in obs:
            parts.append(obs["coverage"].float())
        return torch.cat(parts, dim=1)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        feats = []
        if self.image_keys:
            feats.append(self.image_head(self.image_cnn(self._images(observations))))
        if self.has_map:
            feats.append(self.map_head(self.map_cnn(observations["map"].float())))
        if self.vector_keys:
            feats.append(self.vector_mlp(self._vector(observations)))
        return self.project(torch.cat(feats, dim=1))
