"""Agent motion: the discrete action table, continuous velocities, and the pose update.

The agent's pose is its floor position (world xy), heading ``yaw`` (radians, counter-clockwise
from world +x about +z, as :func:`gpocc_env.core.camera.pose_from_yaw_pitch`) and camera ``pitch``
(radians, > 0 looks up). Translation goes through the collision map (:mod:`.collision`); rotation
never collides (the agent is a cylinder).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from gpocc_env.agent.collision import NavigationGrid
from gpocc_env.agent.config import MotionConfig
from gpocc_env.core.camera import pose_from_yaw_pitch


class Action(IntEnum):
    """Every discrete action; the env's table is a prefix-free subset (see :func:`action_table`)."""

    MOVE_FORWARD = 0
    TURN_LEFT = 1
    TURN_RIGHT = 2
    LOOK_UP = 3
    LOOK_DOWN = 4
    STOP = 5


def action_table(config: MotionConfig) -> tuple[Action, ...]:
    """The discrete actions, in the order of their ``Discrete`` indices."""
    table = [Action.MOVE_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT]
    if config.look_actions:
        table += [Action.LOOK_UP, Action.LOOK_DOWN]
    if config.stop_action:
        table.append(Action.STOP)
    return tuple(table)


def wrap_angle(angle: float) -> float:
    """Angle in radians wrapped to ``[-pi, pi)``."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class AgentPose:
    """Where the agent stands and looks (world frame, z up, metres, radians)."""

    x: float
    y: float
    yaw: float
    pitch: float = 0.0

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])

    def camera_pose(self, floor_z: float, camera_height: float, yaw_offset: float = 0.0) -> np.ndarray:
        """``[4, 4]`` OpenCV camera-to-world pose of a camera on the agent, yawed by ``yaw_offset``."""
        position = np.array([self.x, self.y, floor_z + camera_height])
        return pose_from_yaw_pitch(position, self.yaw + yaw_offset, self.pitch)


@dataclass(frozen=True)
class MotionCommand:
    """One step's motion request: forward distance (metres), turn (radians, CCW), pitch change (radians)."""

    forward: float = 0.0
    turn: float = 0.0
    tilt: float = 0.0
    stop: bool = False


def command_from_discrete(action: Action, config: MotionConfig) -> MotionCommand:
    """The motion of a discrete action."""
    turn, tilt = math.radians(config.turn_deg), math.radians(config.tilt_deg)
    return {
        Action.MOVE_FORWARD: MotionCommand(forward=config.forward_m),
        Action.TURN_LEFT: MotionCommand(turn=turn),
        Action.TURN_RIGHT: MotionCommand(turn=-turn),
        Action.LOOK_UP: MotionCommand(tilt=tilt),
        Action.LOOK_DOWN: MotionCommand(tilt=-tilt),
        Action.STOP: MotionCommand(stop=True),
    }[action]


def command_from_continuous(action: np.ndarray, config: MotionConfig) -> MotionCommand:  # action: [2]
    """``[forward, yaw_rate]`` in ``[-1, 1]`` -> a forward distance and a turn (negative forward backs up)."""
    a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
    return MotionCommand(
        forward=float(a[0]) * config.forward_m, turn=float(a[1]) * math.radians(config.turn_deg)
    )


@dataclass(frozen=True)
class MotionResult:
    pose: AgentPose
    collided: bool
    moved_m: float


def apply_motion(
    pose: AgentPose,
    command: MotionCommand,
    nav: NavigationGrid,
    motion: MotionConfig,
) -> MotionResult:
    """Turn first, then translate along the new heading through the collision map, then tilt.

    Habitat's ``move_forward`` translates along the current heading; a discrete step only does one of
    the three, a continuous step turns and moves (turning first keeps a pure yaw-rate command collision-free).
    """
    yaw = wrap_angle(pose.yaw + command.turn)
    max_pitch = math.radians(motion.max_pitch_deg)
    pitch = float(np.clip(pose.pitch + command.tilt, -max_pitch, max_pitch))
    start = pose.xy
    collided = False
    end = start
    if command.forward != 0.0:
        delta = command.forward * np.array([math.cos(yaw), math.sin(yaw)])
        end, collided = nav.move(start, delta, sliding=motion.sliding)
    moved = float(np.linalg.norm(end - start))
    return MotionResult(AgentPose(float(end[0]), float(end[1]), yaw, pitch), collided, moved)
