"""What the ego vehicle can hit in a street scene: the carriageway's edge, static obstacles, the traffic."""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from gpocc_env.envs.drive.vehicle import rectangles_overlap
from gpocc_env.scenes.streets.splits import StreetScene

CollisionCause = Literal["off_road", "obstacle", "traffic"]


class CollisionChecker:
    """Tests the ego's footprint against one street scene (footprints cached once per scene).

    Args:
        streets: The scene: its road network, static obstacle footprints and traffic templates.
    """

    def __init__(self, streets: StreetScene) -> None:
        self.network = streets.network
        obs = streets.obstacles
        self._static = np.array([[o.cx, o.cy, o.half_x, o.half_y, o.yaw] for o in obs]).reshape(-1, 5)
        self._static_radius = np.hypot(self._static[:, 2], self._static[:, 3])
        self._half = np.array([t.half_extent for t in streets.traffic.templates()]).reshape(-1, 2)
        self._radius = np.hypot(self._half[:, 0], self._half[:, 1])

    def check(self, rect: np.ndarray, poses: np.ndarray) -> CollisionCause | None:
        """What ``rect`` hits (None: nothing).

        Args:
            rect: ``[5]`` the ego's footprint ``(cx, cy, half_x, half_y, yaw)``, world.
            poses: ``[A, 3]`` world ``(x, y, yaw)`` of the traffic now.
        """
        if not self.network.on_road(rect[None, :2])[0]:
            return "off_road"
        own = math.hypot(rect[2], rect[3])
        near = (
            np.hypot(self._static[:, 0] - rect[0], self._static[:, 1] - rect[1]) <= self._static_radius + own
        )
        if (
            near.any() and rectangles_overlap(rect, self._static[near]).any()
        ):  # circles first, then the SAT test
            return "obstacle"
        if len(poses):
            near = np.hypot(poses[:, 0] - rect[0], poses[:, 1] - rect[1]) <= self._radius + own
            if near.any():
                rects = np.column_stack([poses[near, :2], self._half[near], poses[near, 2]])
                if rectangles_overlap(rect, rects).any():
                    return "traffic"
        return None
