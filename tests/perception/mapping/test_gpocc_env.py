"""``GPOcc/Explore-v0`` with the learned mapper: both env checkers, seeded determinism, per-step scores."""

from __future__ import annotations

import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch

import gpocc_env  # noqa: F401  (registers the ids)
from gpocc_env.metrics.occupancy import OccupancyMetrics
from perception.checkpoints import save_checkpoint
from perception.models import GPOccModel, preset
from tests.gpocc_env.agent.fake_scenes import box_room
from tests.perception.mapping.rig import SMALL

# SB3's checker calls every 3D Box an image, the float32 depth map included (see test_ecosystem.py).
SB3_FLOAT_DEPTH = re.compile(r"observation (space )?depth(_\d+)? is an image")


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> str:
    torch.manual_seed(0)
    model = GPOccModel(preset("gpocc_pp", prune_tau=0.0, **SMALL))
    path = tmp_path_factory.mktemp("ckpt") / "gpocc_pp.pt"
    return str(
        save_checkpoint(path, model, mapper_defaults={"anchors_per_ray": 4, "occupancy_threshold": 0.6})
    )


def _env(checkpoint: str, **kwargs) -> gym.Env:
    return gym.make(
        "GPOcc/Explore-v0",
        scene=box_room(size=(5.0, 4.0), divider=True),
        camera={"width": 64, "height": 64},
        mapper="gpocc",
        mapper_kwargs={"checkpoint": checkpoint},
        info_metrics=True,
        reward={"occupancy": 1.0},
        **kwargs,
    )


def _ours(caught) -> list[str]:
    return [
        f"{w.filename}: {w.message}"
        for w in caught
        if not SB3_FLOAT_DEPTH.search(str(w.message))
        and any(s in w.filename for s in ("gpocc_env", "perception", "gymnasium", "stable_baselines3"))
    ]


def test_both_env_checkers_pass_with_the_learned_mapper(checkpoint):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = _env(checkpoint, render_mode="rgb_array")
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            gym_check(env.unwrapped, skip_render_check=False)
            sb3_check(env, warn=True)
        assert _ours(caught) == []
    finally:
        env.close()


def test_seeded_episodes_are_identical_and_scores_match_a_fresh_count(checkpoint):
    runs = []
    for _ in range(2):
        env = _env(checkpoint)
        try:
            obs, info = env.reset(seed=7)
            trace = [(obs, 0.0, info)]
            rng = np.random.default_rng(3)
            base = env.unwrapped
            for _ in range(6):
                obs, reward, _, _, info = env.step(int(rng.integers(env.action_space.n)))
                trace.append((obs, reward, info))
                fresh = OccupancyMetrics()
                fresh.update(
                    base.mapper.labels(), base.ground_truth.labels, base.episode.world.trace.observed()
                )
                assert info["iou"] == pytest.approx(fresh.iou(), nan_ok=True)
                assert info["miou"] == pytest.approx(fresh.miou(), nan_ok=True)
            runs.append(trace)
        finally:
            env.close()
    assert any(np.nan_to_num(info["iou"]) > 0 for _, _, info in runs[0])  # the mapper predicts something
    for (o1, r1, i1), (o2, r2, i2) in zip(*runs, strict=True):
        np.testing.assert_equal(
            (r1, i1["iou"], i1["miou"], i1["scene_iou"]), (r2, i2["iou"], i2["miou"], i2["scene_iou"])
        )
        for key in o1:
            np.testing.assert_array_equal(o1[key], o2[key])
