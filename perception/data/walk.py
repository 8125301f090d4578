"""The data sets' walk: the camera poses of the project's one forward-until-blocked walker.

The walker is :class:`gpocc_env.agent.walker.ForwardUntilBlocked` with the data sets' settings
(:meth:`~gpocc_env.agent.walker.WalkerConfig.data_set`); motion and collisions are the env's own
(:func:`gpocc_env.agent.apply_motion` over the scene's :class:`~gpocc_env.agent.NavigationGrid`).
This module only runs the walk and keeps every ``frames_between``-th pose; the start pose
(:func:`start_pose`) is shared with the walk of a trained policy (:mod:`perception.data.policy_walk`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gpocc_env.agent import (
    Action,
    AgentConfig,
    AgentPose,
    MotionConfig,
    apply_motion,
    command_from_discrete,
    navigation_grid,
)
from gpocc_env.agent.walker import ForwardUntilBlocked, WalkerConfig
from gpocc_env.core.config import StrictConfig
from gpocc_env.scenes import SemanticScene


@dataclass(frozen=True)
class WalkConfig(StrictConfig):
    """Attributes:
    num_frames: Camera poses to return.
    frames_between: Walk steps between two returned poses.
    pitch_rad: Camera pitch (radians, < 0 looks down), fixed over the walk.
    camera_height: Camera height above the floor, metres.
    random_turn_prob: Probability of a turn on open floor (views of several headings).
    start_clearance_m: Extra clearance of the start cell beyond the agent radius, metres.
    """

    num_frames: int = 30
    frames_between: int = 2
    pitch_rad: float = 0.0
    camera_height: float = 1.5
    random_turn_prob: float = 0.15
    start_clearance_m: float = 0.3

    def __post_init__(self) -> None:
        if self.num_frames < 1 or self.frames_between < 1:
            raise ValueError(
                f"WalkConfig: num_frames and frames_between must be >= 1, got {self.num_frames}, {self.frames_between}"
            )
        if not 0.0 <= self.random_turn_prob <= 1.0:
            raise ValueError(f"WalkConfig.random_turn_prob must be in [0, 1], got {self.random_turn_prob}")


def start_pose(scene: SemanticScene, rng: np.random.Generator, config: WalkConfig) -> AgentPose:
    """The walk's start: a free cell of the scene's navigation grid and a uniform heading, drawn from ``rng``.

    Every walk of the data sets starts here (the scripted one and a policy's,
    :mod:`perception.data.policy_walk`), so that the two data sets of one config start each
    sequence at the same pose and differ only by the walk.
    """
    nav = navigation_grid(scene, AgentConfig(camera_height=config.camera_height))
    xy = nav.sample_free_xy(rng, config.start_clearance_m)
    return AgentPose(float(xy[0]), float(xy[1]), float(rng.uniform(-math.pi, math.pi)), config.pitch_rad)


def scripted_walk(scene: SemanticScene, rng: np.random.Generator, config: WalkConfig) -> np.ndarray:
    """Camera poses of a forward-until-blocked-then-turn walk.

    Args:
        scene: The scene (its navigable floor and geometry give the collisions).
        rng: Source of the start pose and the turn choices.
        config: Walk settings.

    Returns:
        ``[num_frames, 4, 4]`` float64 OpenCV camera-to-world poses (world frame).
    """
    motion = MotionConfig()
    nav = navigation_grid(scene, AgentConfig(camera_height=config.camera_height))
    pose = start_pose(scene, rng, config)
    walker = ForwardUntilBlocked(WalkerConfig.data_set(config.random_turn_prob), rng)
    poses = []
    step = 0
    blocked = False
    while len(poses) < config.num_frames:
        if step % config.frames_between == 0:
            poses.append(pose.camera_pose(scene.floor_z, config.camera_height))
        step += 1
        action = walker.act(blocked)
        result = apply_motion(pose, command_from_discrete(action, motion), nav, motion)
        # Blocked: the forward move hit something or went less than half its length.
        blocked = action == Action.MOVE_FORWARD and (
            result.collided or result.moved_m < 0.5 * motion.forward_m
        )
        pose = result.pose
    return np.stack(poses)
