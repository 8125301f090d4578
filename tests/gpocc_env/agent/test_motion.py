"""Discrete and continuous motion and the strict configs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpocc_env.agent import (
    Action,
    AgentConfig,
    AgentPose,
    MotionConfig,
    action_table,
    apply_motion,
    build_navigation_grid,
    command_from_continuous,
    command_from_discrete,
    wrap_angle,
)
from tests.gpocc_env.agent.fake_scenes import box_room


@pytest.fixture(scope="module")
def nav():
    return build_navigation_grid(box_room(size=(4.0, 3.0), table=False), AgentConfig())


def test_action_table_options():
    assert action_table(MotionConfig()) == (Action.MOVE_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT)
    full = action_table(MotionConfig(look_actions=True, stop_action=True))
    assert full[-1] == Action.STOP and Action.LOOK_UP in full and len(full) == 6


def test_discrete_moves(nav):
    cfg = MotionConfig()
    pose = AgentPose(1.0, 1.0, 0.0)
    fwd = apply_motion(pose, command_from_discrete(Action.MOVE_FORWARD, cfg), nav, cfg)
    assert fwd.pose.x == pytest.approx(1.25) and fwd.pose.y == pytest.approx(1.0) and not fwd.collided
    left = apply_motion(pose, command_from_discrete(Action.TURN_LEFT, cfg), nav, cfg)
    assert left.pose.yaw == pytest.approx(math.radians(30)) and left.pose.xy.tolist() == [1.0, 1.0]
    habitat = MotionConfig(turn_deg=10.0)
    right = apply_motion(pose, command_from_discrete(Action.TURN_RIGHT, habitat), nav, habitat)
    assert right.pose.yaw == pytest.approx(math.radians(-10))


def test_pitch_is_clamped(nav):
    cfg = MotionConfig(look_actions=True, max_pitch_deg=30.0)
    pose = AgentPose(1.0, 1.0, 0.0)
    for _ in range(5):
        pose = apply_motion(pose, command_from_discrete(Action.LOOK_UP, cfg), nav, cfg).pose
    assert pose.pitch == pytest.approx(math.radians(30))


def test_forward_into_wall_collides(nav):
    cfg = MotionConfig()
    pose = AgentPose(3.7, 1.5, 0.0)  # facing the east wall at x = 4, radius 0.18
    res = apply_motion(pose, command_from_discrete(Action.MOVE_FORWARD, cfg), nav, cfg)
    assert res.collided and res.pose.x <= 4.0 - 0.18 and res.moved_m < 0.25


def test_continuous_command_scaling():
    cfg = MotionConfig(mode="continuous", forward_m=0.5, turn_deg=20.0)
    c = command_from_continuous(np.array([0.5, -1.0]), cfg)
    assert c.forward == pytest.approx(0.25) and c.turn == pytest.approx(-math.radians(20))
    clipped = command_from_continuous(np.array([3.0, 0.0]), cfg)
    assert clipped.forward == pytest.approx(0.5)


def test_wrap_angle_range():
    for a in np.linspace(-10, 10, 41):
        w = wrap_angle(float(a))
        assert -math.pi <= w < math.pi and math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)


def test_configs_reject_unknown_and_bad_values():
    with pytest.raises(ValueError, match=r"unknown keys \['radiuss'\].*valid keys are .*radius"):
        AgentConfig.from_dict({"radiuss": 0.2})
    with pytest.raises(ValueError, match="mode"):
        MotionConfig(mode="teleport")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="radius"):
        AgentConfig(radius=-1.0)
    with pytest.raises(ValueError, match="only in mode='discrete'"):
        MotionConfig(mode="continuous", stop_action=True)
    assert MotionConfig.from_dict({"turn_deg": 10}).turn_deg == 10
