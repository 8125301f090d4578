"""``GPOcc/Drive-v0`` and ``GPOcc/DriveLaneFollow-v0``: checkers, determinism, control, collisions, scoring."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import gpocc_env  # noqa: F401  (registers the ids)
from gpocc_env.envs import DRIVE_ENV_IDS
from gpocc_env.envs.drive.config import DriveConfig
from gpocc_env.envs.drive.env import IMAGE_KEYS
from gpocc_env.envs.drive.rig import NUSCENES_RIG, camera_poses
from gpocc_env.envs.drive.vehicle import rectangles_overlap, rectangles_overlap_reference
from gpocc_env.envs.drive.views import bev_from_labels

SMALL = {"camera": {"width": 64, "height": 36}, "scene_pool": 1, "split": "val"}


def _ours(caught) -> list[str]:
    return [
        f"{w.filename}: {w.message}"
        for w in caught
        if any(s in w.filename for s in ("gpocc_env", "gymnasium", "stable_baselines3"))
    ]


@pytest.mark.parametrize("env_id", DRIVE_ENV_IDS)
def test_both_checkers_clean(env_id):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, render_mode="rgb_array", **SMALL)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=False)
        sb3_check_env(env, warn=True)
    assert _ours(caught) == []
    assert gym.registry[env_id].max_episode_steps == 200
    env.close()


def test_seeded_determinism():
    runs = []
    for _ in range(2):
        env = gym.make("GPOcc/Drive-v0", **SMALL)
        obs, _ = env.reset(seed=7)
        seq = [obs]
        for k in range(4):
            obs, r, *_ = env.step(np.array([0.1 * k - 0.1, 0.5], np.float32))
            seq.append({**obs, "r": np.array(r)})
        runs.append(seq)
        env.close()
    for a, b in zip(*runs, strict=True):
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_observation_layout():
    env = gym.make(
        "GPOcc/Drive-v0", observation_keys=("images", "depths", "pose", "route", "occupancy_gt"), **SMALL
    )
    obs, _info = env.reset(seed=1)
    assert set(obs) == {*IMAGE_KEYS, "depths", "pose", "route", "occupancy_gt"}
    assert obs["rgb_back"].shape == (36, 64, 3) and obs["depths"].shape == (6, 36, 64)
    assert obs["occupancy_gt"].shape == (100, 100, 16)
    route = obs["route"].reshape(-1, 2)
    assert route[0, 0] > 0 and abs(route[0, 1]) < 1.0  # the next waypoint is ahead, in the lane
    assert np.all(np.diff(np.hypot(route[:, 0], route[:, 1])) > 0)
    # the back camera (110 deg) sees more of the road behind than the front camera's 70 deg
    u = env.unwrapped
    assert u.frames[3].intrinsics.hfov_deg == pytest.approx(110.0) and u.frames[
        0
    ].intrinsics.hfov_deg == pytest.approx(70.0)
    env.close()


def test_rig_yaws_are_the_nuscenes_layout():
    poses = camera_poses(0.0, 0.0, 0.0)
    yaws = [math.degrees(math.atan2(p[1, 2], p[0, 2])) for p in poses]
    assert yaws == pytest.approx([0.0, 55.0, -55.0, 180.0, 110.0, -110.0], abs=1e-9) or yaws[
        3
    ] == pytest.approx(-180.0)
    assert [c.name for c in NUSCENES_RIG][:3] == ["CAM_FRONT", "CAM_FRONT_LEFT", "CAM_FRONT_RIGHT"]
    assert all(p[2, 3] == pytest.approx(1.55) for p in poses)


def test_lane_follower_makes_progress_and_oracle_beats_the_baseline():
    scores = {}
    for mapper in ("oracle", "backprojection"):
        env = gym.make("GPOcc/DriveLaneFollow-v0", mapper=mapper, **SMALL)
        env.reset(seed=3)
        u = env.unwrapped
        ious, mious = [], []
        for _ in range(12):
            _obs, r, term, _trunc, info = env.step(u.expert_action())
            ious.append(info["iou"])
            mious.append(info["miou"])
            assert info["reward_terms"]["occupancy"] == pytest.approx(0.1 * info["iou"])
            assert r == pytest.approx(sum(info["reward_terms"].values()))
            if term:
                break
        assert info["collision"] is None and info["route_progress_m"] > 30.0
        scores[mapper] = (np.mean(ious), np.mean(mious))
        env.close()
    assert scores["backprojection"][0] > 0.0 and scores["oracle"][0] > 0.0
    assert scores["oracle"][1] > scores["backprojection"][1] + 0.05  # classes come from the labels


def test_steering_off_the_road_ends_the_episode():
    env = gym.make("GPOcc/Drive-v0", **SMALL)
    env.reset(seed=2)
    for _ in range(40):
        _, _r, term, _, info = env.step(np.array([1.0, 1.0], np.float32))
        if term:
            break
    assert term and info["collision"] in ("off_road", "obstacle", "traffic")
    assert info["reward_terms"]["collision"] == -10.0 and not info["success"]
    env.close()


def test_paper_grid_is_one_argument_away_and_bad_fields_are_named():
    assert DriveConfig(ego_grid="surroundocc").ego_grid.shape == (200, 200, 16)
    env = gym.make("GPOcc/Drive-v0", ego_grid="surroundocc", observation_keys=("pose", "bev"), **SMALL)
    obs, _ = env.reset(seed=0)
    assert obs["bev"].shape == (200, 200, 1) and env.unwrapped.ground_truth().shape == (200, 200, 16)
    env.close()
    with pytest.raises(ValueError, match="valid keys"):
        gym.make("GPOcc/Drive-v0", camra={"width": 64})
    with pytest.raises(ValueError, match="ego_grid"):
        DriveConfig(ego_grid="nuscenes")


def test_rectangles_overlap_against_reference():
    rng = np.random.default_rng(0)
    a = np.array([0.0, 0.0, 2.3, 0.95, 0.3])
    b = np.column_stack([rng.uniform(-5, 5, (60, 2)), rng.uniform(0.1, 2.0, (60, 2)), rng.uniform(-3, 3, 60)])
    got = rectangles_overlap(a, b)
    assert np.array_equal(got, rectangles_overlap_reference(a, b)) and 5 < got.sum() < 55


def test_bev_is_the_top_class_of_each_column():
    rng = np.random.default_rng(1)
    labels = (rng.random((5, 6, 7)) < 0.3) * rng.integers(1, 17, (5, 6, 7))
    ref = np.zeros((5, 6), np.uint8)
    for i in range(5):
        for j in range(6):
            nz = np.flatnonzero(labels[i, j])
            ref[i, j] = labels[i, j, nz[-1]] if len(nz) else 0
    assert np.array_equal(bev_from_labels(labels.astype(np.uint8)), ref)


def test_step_scores_equal_a_full_grid_count():
    from gpocc_env.core.classes import OUTDOOR_NUM_CLASSES
    from gpocc_env.metrics.occupancy import OccupancyMetrics

    env = gym.make("GPOcc/DriveLaneFollow-v0", **SMALL)
    env.reset(seed=4)
    _, _, _, _, info = env.step(1)
    full = OccupancyMetrics(num_classes=OUTDOOR_NUM_CLASSES)
    full.update(env.unwrapped.prediction(), env.unwrapped.ground_truth())
    assert info["iou"] == pytest.approx(full.iou()) and info["miou"] == pytest.approx(full.miou())
    env.close()
