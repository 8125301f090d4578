"""The road network of a street scene: a grid of two-lane roads, its lanes, and routes along them.

Roads run along x at ``ys[j]`` and along y at ``xs[i]``; they meet at the intersections
``(xs[i], ys[j])``. Every road has one lane per direction and traffic keeps right: a lane's centre is
``lane_width / 2`` to the right of the road's centreline seen in its direction of travel. A route is a
walk over the intersections without U-turns; its lane centreline is a polyline whose corners are
rounded by circular arcs (:func:`fillet_polyline`), resampled every ``step`` metres
(:class:`Polyline`). World frame: z up, metres; headings CCW from +x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TURN_RADIUS_M: float = 4.0  # tangent length of the arc that rounds a 90 deg corner of a lane


@dataclass(frozen=True, eq=False)
class Polyline:
    """A path resampled at (about) even spacing.

    Attributes:
        points: ``[N, 2]`` world xy.
        s: ``[N]`` arc length at each point, metres (``s[0] = 0``).
    """

    points: np.ndarray
    s: np.ndarray

    @classmethod
    def from_points(cls, points: np.ndarray, step: float = 0.5) -> Polyline:  # points: [M, 2] world xy
        """Resample the path through ``points`` every ``step`` metres (the last point kept)."""
        pts = np.asarray(points, dtype=np.float64)
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        keep = np.concatenate([[True], seg > 1e-9])
        pts = pts[keep]
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        if cum[-1] <= 0:
            raise ValueError("Polyline.from_points: the path has no length")
        s = np.append(np.arange(0.0, cum[-1], step), cum[-1])
        xy = np.stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])], axis=1)
        return cls(xy, s)

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def at(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """``([..., 2] xy, [...] heading rad)`` at arc length ``s`` (clamped to the ends)."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        # The segment holding s, then a linear blend of its ends (one search for both outputs).
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2)
        a, b = self.points[i], self.points[i + 1]
        w = ((s - self.s[i]) / (self.s[i + 1] - self.s[i]))[..., None]
        d = b - a
        return a + w * d, np.arctan2(d[..., 1], d[..., 0])

    def project(
        self, xy: np.ndarray, s_hint: float | None = None, window_m: float = 15.0
    ) -> tuple[float, float]:
        """``(s, lateral distance)`` of the nearest polyline point to ``xy`` (``[2]`` world).

        With ``s_hint`` only the points within ``window_m`` of it are searched (a vehicle moves
        little per step, and a route may pass the same place twice).
        """
        idx = np.arange(len(self.s))
        if s_hint is not None:
            idx = idx[np.abs(self.s - s_hint) <= window_m]
        d = np.linalg.norm(self.points[idx] - np.asarray(xy, dtype=np.float64), axis=1)
        k = int(idx[int(np.argmin(d))])
        return float(self.s[k]), float(d.min())


@dataclass(frozen=True, eq=False)
class RoadNetwork:
    """The grid of roads.

    Attributes:
        xs: ``[I]`` x of the roads running along y (sorted), metres.
        ys: ``[J]`` y of the roads running along x (sorted), metres.
        lane_width: Lane width, metres (a road is two lanes wide).
    """

    xs: np.ndarray
    ys: np.ndarray
    lane_width: float

    @property
    def half_width(self) -> float:
        """Half the carriageway, metres."""
        return self.lane_width

    def node_xy(self, node: tuple[int, int]) -> np.ndarray:
        return np.array([self.xs[node[0]], self.ys[node[1]]], dtype=np.float64)

    def neighbours(self, node: tuple[int, int]) -> list[tuple[int, int]]:
        i, j = node
        out = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))]
        return [(a, b) for a, b in out if 0 <= a < len(self.xs) and 0 <= b < len(self.ys)]

    def on_road(self, xy: np.ndarray) -> np.ndarray:
        """``[N, 2]`` world xy -> ``[N]`` bool: on a carriageway (within ``half_width`` of a centreline)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        x, y = xy[:, 0], xy[:, 1]
        in_x = (x >= self.xs[0] - self.half_width) & (x <= self.xs[-1] + self.half_width)
        in_y = (y >= self.ys[0] - self.half_width) & (y <= self.ys[-1] + self.half_width)
        near_v = np.min(np.abs(x[:, None] - self.xs[None]), axis=1) <= self.half_width
        near_h = np.min(np.abs(y[:, None] - self.ys[None]), axis=1) <= self.half_width
        return (near_v & in_y) | (near_h & in_x)

    def random_walk(self, rng: np.random.Generator, segments: int) -> list[tuple[int, int]]:
        """Intersections of a walk of ``segments`` road segments without U-turns (at least 2 nodes)."""
        nodes = [(int(rng.integers(len(self.xs))), int(rng.integers(len(self.ys))))]
        for _ in range(segments):
            options = self.neighbours(nodes[-1])
            if len(nodes) >= 2 and len(options) > 1:
                options = [n for n in options if n != nodes[-2]]
            nodes.append(options[int(rng.integers(len(options)))])
        return nodes

    def lane_path(self, nodes: list[tuple[int, int]], step: float = 0.5) -> Polyline:
        """The right-hand lane's centreline along a walk of intersections, corners rounded."""
        centres = np.array([self.node_xy(n) for n in nodes])
        corners = [centres[0] + _right(centres[1] - centres[0]) * self.lane_width / 2]
        for k in range(1, len(centres) - 1):
            d_in, d_out = centres[k] - centres[k - 1], centres[k + 1] - centres[k]
            a = centres[k] + _right(d_in) * self.lane_width / 2  # a point on the incoming lane line
            b = centres[k] + _right(d_out) * self.lane_width / 2  # ... on the outgoing one
            corners.append(_meet(a, d_in, b, d_out))
        corners.append(centres[-1] + _right(centres[-1] - centres[-2]) * self.lane_width / 2)
        return Polyline.from_points(fillet_polyline(np.array(corners), TURN_RADIUS_M), step)


def _right(d: np.ndarray) -> np.ndarray:
    """Unit vector to the right of direction ``d`` (``[2]``)."""
    d = d / np.linalg.norm(d)
    return np.array([d[1], -d[0]])


def _meet(a: np.ndarray, da: np.ndarray, b: np.ndarray, db: np.ndarray) -> np.ndarray:
    """Intersection of the lines ``a + t da`` and ``b + u db``; ``a`` itself when they are parallel."""
    m = np.array([da, -db]).T
    if abs(np.linalg.det(m)) < 1e-9:
        return a
    t = np.linalg.solve(m, b - a)[0]
    return a + t * da


def fillet_polyline(points: np.ndarray, radius: float, arc_step_deg: float = 10.0) -> np.ndarray:
    """Replace every corner of ``points`` (``[M, 2]``) by a circular arc of tangent length ``radius``.

    The tangent length is capped at half of each adjacent segment so that arcs never overlap.
    Straight-through points (no turn) are kept as they are.
    """
    pts = np.asarray(points, dtype=np.float64)
    out = [pts[0]]
    for k in range(1, len(pts) - 1):
        p, d1, d2 = pts[k], pts[k] - pts[k - 1], pts[k + 1] - pts[k]
        l1, l2 = np.linalg.norm(d1), np.linalg.norm(d2)
        u1, u2 = d1 / l1, d2 / l2
        turn = math.atan2(u1[0] * u2[1] - u1[1] * u2[0], float(u1 @ u2))  # signed, CCW > 0
        if abs(turn) < 1e-6:
            out.append(p)
            continue
        tangent = min(radius, 0.5 * l1, 0.5 * l2)
        r = tangent / math.tan(abs(turn) / 2)
        start = p - u1 * tangent
        normal = np.array([-u1[1], u1[0]]) * math.copysign(1.0, turn)  # towards the arc's centre
        centre = start + normal * r
        a0 = math.atan2(start[1] - centre[1], start[0] - centre[0])
        n = max(2, math.ceil(math.degrees(abs(turn)) / arc_step_deg) + 1)
        for a in np.linspace(a0, a0 + turn, n):
            out.append(centre + r * np.array([math.cos(a), math.sin(a)]))
    out.append(pts[-1])
    return np.array(out)


def wrap_angle(a: float) -> float:
    """Angle in [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi
