"""The env's ``map`` observation with the learned mapper: the ``columns`` fast path equals the 3D fallback."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

import gpocc_env  # noqa: F401  (registers the ids)
from perception.checkpoints import save_checkpoint
from perception.models import GPOccModel, preset
from tests.gpocc_env.agent.fake_scenes import box_room
from tests.perception.mapping.rig import SMALL


def _env(checkpoint: str) -> gym.Env:
    return gym.make(
        "GPOcc/Explore-v0",
        scene=box_room(size=(5.0, 4.0), divider=True),
        camera={"width": 64, "height": 64},
        mapper="gpocc",
        mapper_kwargs={"checkpoint": checkpoint},
        observation={"keys": ("map",)},
    )


def test_map_observation_is_the_same_with_and_without_the_columns_hook(tmp_path):
    torch.manual_seed(0)
    path = str(save_checkpoint(tmp_path / "m.pt", GPOccModel(preset("gpocc_pp", **SMALL))))
    fast, slow = _env(path), _env(path)
    slow.unwrapped.mapper.columns = lambda band: (
        None
    )  # the base default: the env projects labels() / observed()
    try:
        obs_f, _ = fast.reset(seed=3)
        obs_s, _ = slow.reset(seed=3)
        np.testing.assert_array_equal(obs_f["map"], obs_s["map"])
        rng = np.random.default_rng(0)
        for _ in range(3):
            action = int(rng.integers(fast.action_space.n))
            obs_f, *_ = fast.step(action)
            obs_s, *_ = slow.step(action)
            np.testing.assert_array_equal(obs_f["map"], obs_s["map"])
        assert obs_f["map"].max() == 255  # the map shows something
    finally:
        fast.close()
        slow.close()
