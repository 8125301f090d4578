"""Checking what users hand to the env: reset options, start poses and actions (clear errors)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from gpocc_env.agent.collision import NavigationGrid
from gpocc_env.agent.config import MotionConfig
from gpocc_env.agent.motion import (
    Action,
    AgentPose,
    MotionCommand,
    command_from_continuous,
    command_from_discrete,
    wrap_angle,
)

RESET_OPTIONS: tuple[str, ...] = ("scene", "scene_options", "start_pose")


def check_reset_options(options: dict[str, Any] | None) -> dict[str, Any]:
    """The options as a dict; unknown keys are errors listing the valid ones."""
    options = dict(options or {})
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise ValueError(
            f"ExploreEnv.reset: unknown option(s) {unknown}; valid options are {list(RESET_OPTIONS)}"
        )
    return options


def parse_start_pose(option: Any, nav: NavigationGrid, motion: MotionConfig, scene_name: str) -> AgentPose:
    """``(x, y, yaw[, pitch])`` (world metres, radians) -> a navigable :class:`AgentPose`."""
    try:
        values = [float(v) for v in np.asarray(option, dtype=np.float64).reshape(-1)]
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"ExploreEnv.reset: start_pose must be (x, y, yaw[, pitch]) numbers, got {option!r}"
        ) from err
    if len(values) not in (3, 4) or not all(math.isfinite(v) for v in values):
        raise ValueError(
            f"ExploreEnv.reset: start_pose must be 3 or 4 finite numbers (x, y, yaw[, pitch]), got {option!r}"
        )
    x, y, yaw = values[:3]
    pitch = values[3] if len(values) == 4 else 0.0
    if abs(pitch) > math.radians(motion.max_pitch_deg) + 1e-9:
        raise ValueError(
            f"ExploreEnv.reset: start_pose pitch {pitch} rad exceeds max_pitch_deg={motion.max_pitch_deg}"
        )
    if not nav.is_free(np.array([x, y])):
        raise ValueError(
            f"ExploreEnv.reset: start_pose ({x:.3f}, {y:.3f}) is not navigable in scene {scene_name!r} "
            f"(outside the floor or closer than the agent radius {nav.radius} m to an obstacle)"
        )
    return AgentPose(x, y, wrap_angle(yaw), pitch)


def parse_action(
    action: Any, action_space: spaces.Space, actions: Sequence[Action], motion: MotionConfig
) -> MotionCommand:
    """A step's action -> its motion; anything outside the action space is an error naming what is expected."""
    if motion.mode == "discrete":
        try:
            ok = action_space.contains(action)
        except (TypeError, ValueError):
            ok = False
        if not ok or isinstance(action, bool | float):
            names = [a.name.lower() for a in actions]
            raise ValueError(
                f"ExploreEnv.step: invalid action {action!r}; expected an int in [0, {len(actions)}) meaning {names}"
            )
        return command_from_discrete(actions[int(action)], motion)
    a = np.asarray(action, dtype=np.float32) if not isinstance(action, str) else None
    if a is None or a.shape != (2,) or not np.all(np.isfinite(a)) or np.any(np.abs(a) > 1.0 + 1e-6):
        raise ValueError(
            f"ExploreEnv.step: invalid action {action!r}; expected 2 floats in [-1, 1] (forward speed, yaw rate)"
        )
    return command_from_continuous(a, motion)
