"""The driving data builder: six views per step and the ego-grid ground truth in the indoor shard format."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np

from perception.data.drive import DRIVE_SEQUENCE_KEYS, DriveDatasetConfig, build_drive_dataset
from perception.data.shards import read_sequence


def test_drive_dataset_round_trip_and_matches_the_env(tmp_path):
    config = DriveDatasetConfig("val", 1, str(tmp_path / "a"), frames=3, width=48, height=27)
    manifest = json.loads(build_drive_dataset(config).read_text())
    assert manifest["config"]["kind"] == "drive" and manifest["num_frames"] == 3
    seq = read_sequence(tmp_path / "a" / manifest["shards"][0]["file"], 0)
    assert set(seq) == set(DRIVE_SEQUENCE_KEYS)
    assert seq["rgb"].shape == (3, 6, 27, 48, 3) and seq["labels"].shape == (3, 6, 27, 48)
    assert seq["ego_labels"].shape == (3, 100, 100, 16) and seq["ego_labels"].any()
    assert (seq["depth"] > 0).any() and (seq["labels"][seq["depth"] > 0] > 0).all()
    # the same route and ground truth as the env driven by its expert with the same seed
    env = gym.make(
        "GPOcc/DriveLaneFollow-v0",
        split="val",
        scene_index=0,
        camera={"width": 48, "height": 27},
        mapper=None,
        observation_keys=("pose",),
        info_metrics=False,
    )
    obs, _ = env.reset(seed=0)
    assert np.allclose(seq["ego_pose"][0], obs["pose"], atol=1e-5)
    env.step(env.unwrapped.expert_action())
    assert np.array_equal(seq["ego_labels"][1], env.unwrapped.ground_truth())
    env.close()
    # byte-identical on a rebuild
    again = json.loads(
        build_drive_dataset(
            DriveDatasetConfig("val", 1, str(tmp_path / "b"), frames=3, width=48, height=27)
        ).read_text()
    )
    assert again["shards"][0]["sha256"] == manifest["shards"][0]["sha256"]
