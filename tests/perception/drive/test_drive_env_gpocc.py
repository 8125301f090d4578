"""``gym.make("GPOcc/Drive-v0", mapper="gpocc")``: the checkpoint loads lazily, the map has the outdoor classes."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import gpocc_env  # noqa: F401  (registers the ids)
from perception.drive.mapper import LazySurroundGPOccMapper, SurroundGPOccMapper

SMALL = {
    "camera": {"width": 64, "height": 36},
    "scene_pool": 1,
    "split": "val",
    "ego_grid": {"shape": [20, 20, 16]},
}


def test_the_checkpoint_loads_into_drive_at_the_first_reset(tiny_drive_checkpoint):
    env = gym.make(
        "GPOcc/Drive-v0", mapper="gpocc", mapper_kwargs={"checkpoint": tiny_drive_checkpoint}, **SMALL
    )
    mapper = env.unwrapped.mapper
    assert isinstance(mapper, LazySurroundGPOccMapper) and not mapper.built
    obs, info = env.reset(seed=0)
    assert mapper.built and mapper.build().config.image_size == (64, 32)  # the checkpoint's defaults
    obs, _, _, _, info = env.step(np.array([0.0, 0.5], np.float32))
    pred = env.unwrapped.prediction()
    assert pred.shape == (20, 20, 16) and pred.max() < 17 and pred.any()
    assert obs["bev"].shape == (20, 20, 1) and np.isfinite(info["iou"])
    env.close()


def test_unknown_mapper_kwargs_and_missing_checkpoints_fail_at_make(tiny_drive_checkpoint, tmp_path):
    with pytest.raises(ValueError, match="unknown mapper_kwargs"):
        gym.make(
            "GPOcc/Drive-v0", mapper="gpocc", mapper_kwargs={"checkpoint": tiny_drive_checkpoint, "tau": 1}
        )
    with pytest.raises(FileNotFoundError):
        gym.make("GPOcc/Drive-v0", mapper="gpocc", mapper_kwargs={"checkpoint": str(tmp_path / "none.pt")})


def test_both_checkers_clean_with_the_learned_mapper(tiny_drive_checkpoint):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(
        "GPOcc/Drive-v0", mapper="gpocc", mapper_kwargs={"checkpoint": tiny_drive_checkpoint}, **SMALL
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env, warn=True)
    ours = [
        str(w.message)
        for w in caught
        if any(s in w.filename for s in ("gpocc_env", "perception", "gymnasium"))
    ]
    assert ours == []
    env.close()


def test_the_occupancy_threshold_and_fusion_use_are_mapper_settings(tiny_drive_checkpoint):
    m = SurroundGPOccMapper.from_checkpoint(tiny_drive_checkpoint, fusion="per_view", occupancy_threshold=0.5)
    assert m.config.fusion == "per_view" and m.config.image_size == (64, 32)
    with pytest.raises(ValueError, match="fusion"):
        SurroundGPOccMapper.from_checkpoint(tiny_drive_checkpoint, fusion="sideways")


def test_import_gpocc_env_loads_no_perception_or_torch():
    code = (
        "import sys, gpocc_env; print(any(m.split('.')[0] in ('perception', 'torch') for m in sys.modules))"
    )
    assert (
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout.strip()
        == "False"
    )


def test_the_papers_grid_is_one_argument_away(tiny_drive_checkpoint):
    small = {k: v for k, v in SMALL.items() if k != "ego_grid"}
    env = gym.make(
        "GPOcc/Drive-v0",
        mapper="gpocc",
        mapper_kwargs={"checkpoint": tiny_drive_checkpoint},
        ego_grid="surroundocc",
        observation_keys=("pose",),
        **small,
    )
    env.reset(seed=0)
    pred = env.unwrapped.prediction()
    assert pred.shape == (200, 200, 16) and pred.max() < 17
    env.close()
