"""Typed configuration of the agent's body and motion."""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass

from gpocc_env.core.config import StrictConfig, is_number


def _check_positive(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not (is_number(value) and math.isfinite(value) and value > 0):
            raise ValueError(f"{owner}.{name} must be a positive finite number, got {value!r}")


@dataclass(frozen=True)
class AgentConfig(StrictConfig):
    """The agent's body: an upright cylinder standing on the navigable floor.

    Attributes:
        radius: Cylinder radius, metres (Habitat's LoCoBot-like 0.18 m).
        height: Cylinder height, metres; with ``step_height`` it sets the collision band.
        camera_height: Height of the camera(s) above the floor, metres.
        step_height: Geometry below ``floor + step_height`` (rugs, thresholds) does not block the agent.
        collision_cell: Cell of the 2D obstacle raster used for collisions, metres.
    """

    radius: float = 0.18
    height: float = 1.5
    camera_height: float = 1.5
    step_height: float = 0.1
    collision_cell: float = 0.025

    def __post_init__(self) -> None:
        _check_positive(
            "AgentConfig", radius=self.radius, height=self.height, camera_height=self.camera_height
        )
        _check_positive("AgentConfig", collision_cell=self.collision_cell)
        if not 0.0 <= self.step_height < self.height:
            raise ValueError(
                f"AgentConfig.step_height must be in [0, height={self.height}), got {self.step_height}"
            )
        if self.collision_cell > self.radius / 2:
            raise ValueError(
                f"AgentConfig.collision_cell={self.collision_cell} must be at most radius / 2 = {self.radius / 2} "
                "so that the inflated obstacles cannot be skipped"
            )


ActionMode = typing.Literal["discrete", "continuous"]


@dataclass(frozen=True)
class MotionConfig(StrictConfig):
    """How actions move the agent (Habitat defaults: forward 0.25 m, tilt 15 deg; turn 30 deg for exploration).

    Attributes:
        mode: ``"discrete"`` (a ``Discrete`` action table) or ``"continuous"`` (``Box(-1, 1, (2,))`` of
            normalised forward speed and yaw rate).
        forward_m: Forward step of ``move_forward`` (and the top speed of continuous mode), metres per step.
        turn_deg: Turn of ``turn_left`` / ``turn_right`` (and the top yaw rate of continuous mode), degrees.
        look_actions: Add ``look_up`` / ``look_down`` to the discrete table.
        tilt_deg: Pitch change of a look action, degrees.
        max_pitch_deg: Pitch is clamped to ``[-max_pitch_deg, max_pitch_deg]``.
        stop_action: Add ``stop`` to the discrete table; it ends the episode (``terminated``).
        sliding: Slide along obstacles instead of stopping at them (Habitat's default).
    """

    mode: ActionMode = "discrete"
    forward_m: float = 0.25
    turn_deg: float = 30.0
    look_actions: bool = False
    tilt_deg: float = 15.0
    max_pitch_deg: float = 45.0
    stop_action: bool = False
    sliding: bool = True

    def __post_init__(self) -> None:
        if self.mode not in ("discrete", "continuous"):
            raise ValueError(f"MotionConfig.mode must be 'discrete' or 'continuous', got {self.mode!r}")
        _check_positive(
            "MotionConfig", forward_m=self.forward_m, turn_deg=self.turn_deg, tilt_deg=self.tilt_deg
        )
        if not 0.0 <= self.max_pitch_deg < 90.0:
            raise ValueError(f"MotionConfig.max_pitch_deg must be in [0, 90), got {self.max_pitch_deg}")
        if self.mode == "continuous" and (self.look_actions or self.stop_action):
            raise ValueError("MotionConfig: look_actions and stop_action exist only in mode='discrete'")
