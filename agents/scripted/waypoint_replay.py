"""Waypoint replay: walk a given list of poses (e.g. the posed frames of an EmbodiedOcc-ScanNet sequence).

The env has no teleport, so the agent starts at the first pose (through ``reset_options()``, which
gives ``options["start_pose"]``) and walks to each next pose with turn / forward actions: turn
towards the waypoint, step forward until within ``reach_m``, then (``align_yaw``) turn to the
waypoint's heading, and go on. A waypoint it keeps bumping into is skipped. After the last pose it
turns on the spot (``finished`` is True).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.scripted.base import (
    TURN_LEFT,
    MotionModel,
    Observation,
    ScriptedAgent,
    require_keys,
    steer_towards,
)
from gpocc_env.agent.motion import wrap_angle
from gpocc_env.core.config import StrictConfig, is_int
from gpocc_env.core.grid import heading_yaw


def poses_from_cam_to_world(cam_to_world: np.ndarray) -> np.ndarray:  # [N, 4, 4] OpenCV camera-to-world
    """``[N, 3]`` floor poses ``(x, y, yaw)`` of posed camera frames (world frame; yaw of the optical axis)."""
    mats = np.asarray(cam_to_world, dtype=np.float64)
    if mats.ndim != 3 or mats.shape[1:] != (4, 4):
        raise ValueError(
            f"poses_from_cam_to_world: expected [N, 4, 4] camera-to-world poses, got {mats.shape}"
        )
    return np.array([[m[0, 3], m[1, 3], heading_yaw(m)] for m in mats], dtype=np.float64)


@dataclass(frozen=True)
class WaypointReplayConfig(StrictConfig):
    """Attributes:
    reach_m: A waypoint is reached within this distance, metres (half a forward step by default).
    align_yaw: At each reached waypoint, turn to its heading before going on.
    max_collisions: Skip a waypoint after this many blocked moves towards it.
    motion: The env's step and turn sizes.
    """

    reach_m: float = 0.15
    align_yaw: bool = True
    max_collisions: int = 4
    motion: MotionModel = field(default_factory=MotionModel)

    def __post_init__(self) -> None:
        if not self.reach_m > 0:
            raise ValueError(f"WaypointReplayConfig.reach_m must be positive, got {self.reach_m}")
        if not (is_int(self.max_collisions) and self.max_collisions > 0):
            raise ValueError(
                f"WaypointReplayConfig.max_collisions must be a positive int, got {self.max_collisions!r}"
            )


class WaypointReplayAgent(ScriptedAgent):
    """Follows ``waypoints`` (see the module docstring); needs the ``pose`` observation.

    Args:
        waypoints: ``[N, 3]`` world ``(x, y, yaw)`` poses (or ``[N, 4]`` with pitch, ignored after the first);
            the first must be navigable (it is the start pose).
        config: Tolerances.
    """

    name = "waypoint"

    def __init__(self, waypoints: np.ndarray, config: WaypointReplayConfig | None = None) -> None:
        super().__init__(None)
        wp = np.asarray(waypoints, dtype=np.float64)
        if wp.ndim != 2 or wp.shape[1] not in (3, 4) or len(wp) == 0 or not np.all(np.isfinite(wp)):
            raise ValueError(
                f"WaypointReplayAgent: waypoints must be a finite [N, 3] (x, y, yaw) array, got {wp.shape}"
            )
        self.waypoints = wp
        self.config = config or WaypointReplayConfig()
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.index = 1  # waypoint 0 is the start pose
        self._collisions = 0
        self._aligning = False
        self._last_forward = False

    @property
    def finished(self) -> bool:
        return self.index >= len(self.waypoints)

    def reset_options(self) -> dict[str, Any]:
        return {"start_pose": tuple(float(v) for v in self.waypoints[0])}

    def world_pose(self, pose: np.ndarray) -> np.ndarray:  # pose: [4] start frame (x ahead, y left, yaw)
        """``[3]`` world ``(x, y, yaw)`` from the start-frame ``pose`` observation (the start is waypoint 0)."""
        x0, y0, yaw0 = self.waypoints[0, :3]
        c, s = math.cos(yaw0), math.sin(yaw0)
        return np.array(
            [x0 + c * pose[0] - s * pose[1], y0 + s * pose[0] + c * pose[1], wrap_angle(yaw0 + pose[2])]
        )

    def act(self, observation: Observation, info: Mapping[str, Any]) -> int:
        require_keys("WaypointReplayAgent", observation, ("pose",))
        cfg = self.config
        if self._last_forward and bool(info.get("collided", False)):
            self._collisions += 1
        while not self.finished:
            x, y, yaw = self.world_pose(np.asarray(observation["pose"], dtype=np.float64))
            tx, ty, tyaw = self.waypoints[self.index, :3]
            if self._aligning:
                err = wrap_angle(tyaw - yaw)
                if abs(err) > 0.5 * cfg.motion.turn_rad + 1e-6:
                    return self._emit(steer_towards(err, cfg.motion.turn_rad))
                self._advance()
                continue
            if math.hypot(tx - x, ty - y) <= cfg.reach_m or self._collisions >= cfg.max_collisions:
                if cfg.align_yaw and self._collisions < cfg.max_collisions:
                    self._aligning = True
                else:
                    self._advance()
                continue
            return self._emit(
                steer_towards(wrap_angle(math.atan2(ty - y, tx - x) - yaw), cfg.motion.turn_rad)
            )
        return self._emit(TURN_LEFT)

    def _advance(self) -> None:
        self.index += 1
        self._collisions = 0
        self._aligning = False

    def _emit(self, action: int) -> int:
        self._last_forward = action == 0
        return action
