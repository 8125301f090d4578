"""Env configs (strict from_dict, checks) and the variant registration."""

from __future__ import annotations

import math

import pytest

from gpocc_env.envs.config import CameraConfig, ExploreConfig, ObservationConfig, RewardConfig
from gpocc_env.envs.registration import VARIANTS, merge_variant


def test_nested_from_dict_builds_sub_configs_and_rejects_unknown_keys():
    cfg = ExploreConfig.from_dict({"camera": {"width": 64, "num_cameras": 2}, "reward": {"step": 0.01}})
    assert isinstance(cfg.camera, CameraConfig) and cfg.camera.width == 64 and cfg.camera.num_cameras == 2
    assert cfg.reward.step == 0.01 and cfg.reward.coverage == 0.02
    with pytest.raises(
        ValueError, match=r"CameraConfig.from_dict: unknown keys \['fov'\]; valid keys are .*hfov_deg"
    ):
        ExploreConfig.from_dict({"camera": {"fov": 90}})
    with pytest.raises(ValueError, match="coverage_kind"):
        RewardConfig(coverage_kind="ratio")  # type: ignore[arg-type]


def test_camera_rig_offsets():
    assert CameraConfig(num_cameras=4).yaw_offsets_rad == pytest.approx(
        (0, math.pi / 2, math.pi, 3 * math.pi / 2)
    )
    assert CameraConfig(num_cameras=2, yaw_offsets_deg=(0, 45)).yaw_offsets_rad == pytest.approx(
        (0, math.pi / 4)
    )
    with pytest.raises(ValueError, match="yaw_offsets_deg has 1 values"):
        CameraConfig(num_cameras=2, yaw_offsets_deg=(0,))


def test_default_keys_depend_on_the_mapper():
    assert ExploreConfig().resolved_keys() == ("rgb", "pose", "map", "coverage")  # depth on request
    assert "map" not in ExploreConfig(mapper=None).resolved_keys()
    with pytest.raises(ValueError, match="map_channels"):
        ObservationConfig(map_channels=("walls",))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="need a mapper"):
        ExploreConfig(mapper=None, reward=RewardConfig(occupancy=1.0))


def test_merge_variant_keeps_the_variant_settings():
    merged = merge_variant(VARIANTS["GPOcc/ExploreMultiView-v0"], {"camera": {"width": 64}, "split": "val"})
    assert merged == {"camera": {"num_cameras": 4, "width": 64}, "split": "val"}
    user = CameraConfig(num_cameras=2)
    assert merge_variant(VARIANTS["GPOcc/ExploreMultiView-v0"], {"camera": user})["camera"] is user
