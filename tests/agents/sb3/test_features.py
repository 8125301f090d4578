from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.sb3.features import ExploreFeaturesExtractor, FeaturesConfig


def _space(rgb_first: bool) -> gym.spaces.Dict:
    rgb = (3, 32, 32) if rgb_first else (32, 32, 3)
    return gym.spaces.Dict(
        {
            "rgb": gym.spaces.Box(0, 255, rgb, np.uint8),
            "depth": gym.spaces.Box(0.0, 10.0, (32, 32, 1), np.float32),
            "map": gym.spaces.Box(0, 255, (3, 64, 64), np.uint8),
            "pose": gym.spaces.Box(-1000, 1000, (4,), np.float32),
            "coverage": gym.spaces.Box(0.0, 1.0, (1,), np.float32),
        }
    )


@pytest.mark.parametrize("rgb_first", [True, False])
def test_extractor_output_and_gradients(rgb_first):
    space = _space(rgb_first)
    ext = ExploreFeaturesExtractor(space, FeaturesConfig(features_dim=48))
    torch.manual_seed(0)
    obs = {k: torch.rand((2, *s.shape)) * (10.0 if k == "depth" else 1.0) for k, s in space.spaces.items()}
    out = ext(obs)
    assert out.shape == (2, 48)
    out.sum().backward()
    assert all(p.grad is not None for p in ext.parameters())


def test_extractor_uses_every_branch():
    space = _space(True)
    ext = ExploreFeaturesExtractor(space)
    torch.manual_seed(0)
    obs = {k: torch.rand((1, *s.shape)) for k, s in space.spaces.items()}
    base = ext(obs)
    for key in space.spaces:
        changed = dict(obs)
        changed[key] = obs[key] + 0.5
        assert not torch.allclose(ext(changed), base), key


def test_extractor_skips_missing_branches_and_rejects_empty_spaces():
    only_map = gym.spaces.Dict({"map": gym.spaces.Box(0, 255, (2, 32, 32), np.uint8)})
    assert ExploreFeaturesExtractor(only_map)({"map": torch.zeros(1, 2, 32, 32)}).shape == (1, 256)
    with pytest.raises(ValueError, match="none of"):
        ExploreFeaturesExtractor(gym.spaces.Dict({"occupancy": gym.spaces.Box(0, 255, (4, 4, 4), np.uint8)}))
