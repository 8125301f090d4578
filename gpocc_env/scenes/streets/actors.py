"""Vehicles and people of the street scenes: box templates of the nuScenes classes and traffic along lanes.

An actor is a template (a few boxes in its own frame: x forward, y left, z up, origin at the centre of
its footprint on the ground) plus either a fixed pose (parked vehicles, which are part of the static
scene) or a path it follows at constant speed (:class:`Traffic`: vehicles along their lanes,
pedestrians around the sidewalks of a block). Moving actors are not scene parts: the env draws them
as the renderer's dynamic geometry and rasterises them into the ground truth at their pose of the
step. :class:`Traffic` gives the free-running poses at a time; :class:`TrafficState` (what the env
uses) advances the actors step by step and holds a vehicle while something stands on its path ahead.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from gpocc_env.core.classes import OutdoorClassId as C
from gpocc_env.scenes.procedural.primitives import Geom, box
from gpocc_env.scenes.streets.network import Polyline


@dataclass(frozen=True, eq=False)
class ActorTemplate:
    """A vehicle or person as boxes in its own frame.

    Attributes:
        class_id: Outdoor class (:class:`~gpocc_env.core.classes.OutdoorClassId`).
        boxes: ``[K, 2, 3]`` min / max corner of each box, actor frame, metres.
        colors: ``[K, 4]`` uint8 RGBA of each box.
    """

    class_id: int
    boxes: np.ndarray
    colors: np.ndarray

    @functools.cached_property
    def half_extent(self) -> np.ndarray:
        """``[2]`` half length and half width of the footprint, metres."""
        return np.maximum(np.abs(self.boxes[:, 0, :2]), np.abs(self.boxes[:, 1, :2])).max(axis=0)

    @functools.cached_property
    def radius(self) -> float:
        """Radius of the circle around the footprint, metres."""
        return float(np.linalg.norm(self.half_extent))

    def geoms(self, x: float, y: float, yaw: float) -> list[Geom]:
        """The boxes placed at ``(x, y)`` with heading ``yaw`` (world), coloured."""
        transform = _pose_matrix(x, y, yaw)
        return [
            Geom(g.vertices, g.faces, self.colors[k]).transformed(transform)
            for k, g in enumerate(box(tuple(lo), tuple(hi)) for lo, hi in self.boxes)
        ]


def _template(class_id: int, rgba: tuple[int, int, int], boxes: list[tuple[tuple, tuple]]) -> ActorTemplate:
    dark = tuple(int(c * 0.45) for c in rgba)
    colors = np.array([(*(rgba if k % 2 == 0 else dark), 255) for k in range(len(boxes))], dtype=np.uint8)
    return ActorTemplate(class_id, np.array(boxes, dtype=np.float64), colors)


def _body(length: float, width: float, z0: float, z1: float, x0: float = 0.0) -> tuple[tuple, tuple]:
    return ((x0 - length / 2, -width / 2, z0), (x0 + length / 2, width / 2, z1))


# Sizes: typical nuScenes box sizes of each category, metres (length, width, height).
TEMPLATES: dict[str, ActorTemplate] = {
    "car": _template(C.CAR, (70, 110, 170), [_body(4.5, 1.9, 0.15, 1.0), _body(2.4, 1.7, 1.0, 1.55, -0.2)]),
    "truck": _template(
        C.TRUCK, (200, 200, 190), [_body(5.0, 2.5, 0.3, 3.2, -1.0), _body(2.0, 2.4, 0.3, 2.6, 2.5)]
    ),
    "bus": _template(C.BUS, (210, 170, 40), [_body(11.0, 2.6, 0.3, 2.0), _body(11.0, 2.5, 2.0, 3.2)]),
    "trailer": _template(C.TRAILER, (150, 120, 100), [_body(8.0, 2.5, 0.4, 3.0)]),
    "construction_vehicle": _template(
        C.CONSTRUCTION_VEHICLE, (230, 170, 20), [_body(6.0, 2.6, 0.3, 2.0), _body(2.0, 2.2, 2.0, 3.2, -1.5)]
    ),
    "motorcycle": _template(
        C.MOTORCYCLE, (60, 60, 60), [_body(2.1, 0.7, 0.2, 0.9), _body(0.6, 0.5, 0.9, 1.5, -0.2)]
    ),
    "bicycle": _template(
        C.BICYCLE, (40, 120, 60), [_body(1.8, 0.5, 0.3, 0.9), _body(0.5, 0.4, 0.9, 1.6, -0.2)]
    ),
    "pedestrian": _template(
        C.PEDESTRIAN, (180, 90, 70), [_body(0.4, 0.5, 0.0, 1.45), _body(0.25, 0.25, 1.45, 1.75)]
    ),
}
MOVING_VEHICLES: tuple[str, ...] = ("car", "car", "car", "truck", "bus", "motorcycle", "bicycle")
PARKED_VEHICLES: tuple[str, ...] = ("car", "car", "car", "truck", "trailer", "motorcycle", "bicycle")
SPEED_M_S: dict[str, tuple[float, float]] = {  # (min, max) cruising speed per template
    "car": (5.0, 9.0),
    "truck": (4.0, 7.0),
    "bus": (4.0, 7.0),
    "motorcycle": (5.0, 9.0),
    "bicycle": (2.5, 4.5),
    "pedestrian": (0.9, 1.5),
}


def _pose_matrix(x: float, y: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    m[:2, 3] = (x, y)
    return m


@dataclass(frozen=True, eq=False)
class MovingActor:
    """An actor following ``path`` from arc length ``s0`` at ``speed`` m/s (``loop``: wraps around)."""

    template: str
    path: Polyline
    s0: float
    speed: float
    loop: bool = False


@dataclass(eq=False)
class Traffic:
    """The moving actors of a street scene and their triangle soup for the renderer.

    Attributes:
        actors: The moving actors.
    """

    actors: list[MovingActor]
    _soups: dict[str, tuple[np.ndarray, ...]] = field(default_factory=dict, repr=False)
    _memo: tuple[float, np.ndarray] | None = field(default=None, repr=False)

    def poses(self, t: float) -> np.ndarray:
        """``[A, 3]`` world ``(x, y, yaw)`` of every actor at time ``t`` seconds (read-only; the last time is memoised)."""
        memo = self._memo
        if memo is not None and memo[0] == t:
            return memo[1]
        out = np.zeros((len(self.actors), 3))
        for k, a in enumerate(self.actors):
            s = a.s0 + a.speed * t
            s = s % a.path.length if a.loop else min(s, a.path.length)
            xy, heading = a.path.at(s)
            out[k] = (xy[0], xy[1], float(heading))
        out.setflags(write=False)
        self._memo = (t, out)
        return out

    def templates(self) -> list[ActorTemplate]:
        return [TEMPLATES[a.template] for a in self.actors]

    def soup(
        self, poses: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # poses: [A, 3]
        """``(positions [3T, 3], normals [3T, 3], colors [3T, 4] uint8, class ids [3T] uint8)`` world, at ``poses``."""
        parts = []
        for a, (x, y, yaw) in zip(self.actors, poses, strict=True):
            pos, nrm, col, cls = self._local_soup(a.template)
            c, s = math.cos(yaw), math.sin(yaw)
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            parts.append((pos @ rot.T + (x, y, 0.0), nrm @ rot.T, col, cls))
        if not parts:
            z3 = np.zeros((0, 3))
            return z3, z3, np.zeros((0, 4), np.uint8), np.zeros(0, np.uint8)
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(4))  # type: ignore[return-value]

    def _local_soup(self, name: str) -> tuple[np.ndarray, ...]:
        if name not in self._soups:
            tpl = TEMPLATES[name]
            pos, nrm, col = [], [], []
            for geom in tpl.geoms(0.0, 0.0, 0.0):
                tri = geom.vertices[geom.faces]  # [F, 3, 3]
                n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
                n /= np.linalg.norm(n, axis=1, keepdims=True)
                pos.append(tri.reshape(-1, 3))
                nrm.append(np.repeat(n, 3, axis=0))
                col.append(np.tile(geom.color, (tri.shape[0] * 3, 1)))
            p = np.concatenate(pos)
            self._soups[name] = (
                p,
                np.concatenate(nrm),
                np.concatenate(col),
                np.full(len(p), tpl.class_id, np.uint8),
            )
        return self._soups[name]


class TrafficState:
    """The traffic of one episode: each actor's arc length, advanced step by step, keeping gaps.

    A vehicle holds its position while the ego vehicle or another vehicle stands on its path within
    ``gap_m`` ahead (so queues form behind the ego and nobody drives into anybody from behind);
    pedestrians hold while the ego is within ``gap_m`` of their path ahead. Otherwise every actor
    moves at its own speed. Deterministic: the state depends only on the ego's positions. All
    actors are evaluated at once: their paths are concatenated into one array.

    Args:
        traffic: The scene's actors (shared, not modified).
        gap_m: Look-ahead of the gap rule, metres.
    """

    LOOK_STEP_M = 1.0
    CLEARANCE_M = 2.2  # a body point this close to a look-ahead point blocks the path

    def __init__(self, traffic: Traffic, gap_m: float = 8.0) -> None:
        actors = traffic.actors
        self.traffic = traffic
        self.s = np.array([a.s0 for a in actors], dtype=np.float64)
        self.gap_m = float(gap_m)
        self._pedestrian = np.array([a.template == "pedestrian" for a in actors], dtype=bool)
        self._speed = np.array([a.speed for a in actors], dtype=np.float64)
        self._loop = np.array([a.loop for a in actors], dtype=bool)
        self._length = np.array([a.path.length for a in actors], dtype=np.float64)
        self._half = np.array([TEMPLATES[a.template].half_extent[0] for a in actors], dtype=np.float64)
        counts = [len(a.path.s) for a in actors]
        self._first = (
            np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
            if actors
            else np.zeros(0, np.int64)
        )
        self._count = np.array(counts, dtype=np.int64)
        self._pts = np.concatenate([a.path.points for a in actors]) if actors else np.zeros((0, 2))
        self._arc = np.concatenate([a.path.s for a in actors]) if actors else np.zeros(0)
        self._step = np.array([a.path.s[1] - a.path.s[0] if len(a.path.s) > 1 else 1.0 for a in actors])
        self._ahead = np.arange(self.LOOK_STEP_M, self.gap_m + 1e-9, self.LOOK_STEP_M)

    def _at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # s: [A, ...] arc length per actor
        """``([A, ..., 2] xy, [A, ...] heading)`` of every actor's path at ``s`` (wrapped or clamped)."""
        shape = (-1,) + (1,) * (s.ndim - 1)
        length = self._length.reshape(shape)
        s = np.where(self._loop.reshape(shape), np.mod(s, length), np.clip(s, 0.0, length))
        count = self._count.reshape(shape)
        # Paths are resampled at an even step (the last segment shorter): the segment index is s / step.
        i = np.clip(np.floor(s / self._step.reshape(shape)).astype(np.int64), 0, count - 2)
        i = i + self._first.reshape(shape)
        a, b = self._pts[i], self._pts[i + 1]
        w = ((s - self._arc[i]) / (self._arc[i + 1] - self._arc[i]))[..., None]
        d = b - a
        return a + w * d, np.arctan2(d[..., 1], d[..., 0])

    def poses(self, s: np.ndarray | None = None) -> np.ndarray:  # s: [A] arc lengths (default: now)
        """``[A, 3]`` world ``(x, y, yaw)`` of every actor now (or at arc lengths ``s``)."""
        if len(self.s) == 0:
            return np.zeros((0, 3))
        xy, heading = self._at(self.s if s is None else np.asarray(s, dtype=np.float64))
        return np.column_stack([xy, heading])

    def advance(
        self, dt: float, ego: np.ndarray | None = None
    ) -> None:  # ego: [5] (cx, cy, half_x, half_y, yaw)
        """Move every actor whose path ahead is clear by ``speed * dt`` metres.

        A body (a vehicle's or the ego's) is its centre and the centres of its front and back ends.
        """
        n = len(self.s)
        if n == 0:
            return
        poses = self.poses()
        bodies = _body_points(poses[:, :2], poses[:, 2], self._half).reshape(-1, 2)  # [3A, 2]
        owner = np.repeat(np.arange(n), 3)
        usable = ~self._pedestrian[owner]  # pedestrians block nobody
        if ego is not None:
            bodies = np.concatenate([bodies, _body_points(ego[None, :2], ego[None, 4], ego[None, 2])[0]])
            owner = np.concatenate([owner, [-1, -1, -1]])
            usable = np.concatenate([usable, [True, True, True]])
        pts, _ = self._at(self.s[:, None] + self._ahead[None])  # [A, L, 2]
        near = (
            np.linalg.norm(pts[:, :, None, :] - bodies[None, None], axis=-1) < self.CLEARANCE_M
        )  # [A, L, M]
        counts = usable[None] & (owner[None] != np.arange(n)[:, None])  # [A, M]: not itself
        counts &= ~self._pedestrian[:, None] | (owner[None] == -1)  # pedestrians only mind the ego
        blocked = (near & counts[:, None, :]).any(axis=(1, 2))
        self.s = np.where(blocked, self.s, self.s + self._speed * dt)


def traffic_state_reference_step(state: TrafficState, dt: float, ego: np.ndarray | None) -> np.ndarray:
    """Loop version of :meth:`TrafficState.advance`'s new arc lengths (for tests; the state is not changed)."""
    actors = state.traffic.actors
    poses = np.array(
        [
            [*a.path.at(_wrap(a, s))[0], a.path.at(_wrap(a, s))[1]]
            for a, s in zip(actors, state.s, strict=True)
        ]
    )
    out = state.s.copy()
    for k, a in enumerate(actors):
        blockers = []
        if a.template != "pedestrian":
            for j, b in enumerate(actors):
                if j != k and b.template != "pedestrian":
                    blockers += list(
                        _body_points(
                            poses[j : j + 1, :2], poses[j : j + 1, 2], [TEMPLATES[b.template].half_extent[0]]
                        )[0]
                    )
        if ego is not None:
            blockers += list(_body_points(ego[None, :2], ego[None, 4], ego[None, 2])[0])
        clear = True
        for d in state._ahead:
            p = a.path.at(_wrap(a, state.s[k] + d))[0]
            if any(np.linalg.norm(p - q) < state.CLEARANCE_M for q in blockers):
                clear = False
        if clear:
            out[k] += a.speed * dt
    return out


def _wrap(actor: MovingActor, s: float) -> float:
    return s % actor.path.length if actor.loop else min(max(s, 0.0), actor.path.length)


def _body_points(xy: np.ndarray, yaw: np.ndarray, half_length: np.ndarray) -> np.ndarray:
    """``[N, 3, 2]`` centre, front and back of ``N`` bodies (``xy [N, 2]``, ``yaw [N]``, ``half_length [N]``)."""
    d = np.stack([np.cos(yaw), np.sin(yaw)], axis=-1) * np.asarray(half_length)[:, None]
    return np.stack([xy, xy + d, xy - d], axis=1)


def points_in_actors(
    points: np.ndarray,  # [N, 3] world
    templates: list[ActorTemplate],
    poses: np.ndarray,  # [A, 3] world (x, y, yaw)
) -> np.ndarray:
    """``[N]`` uint8 class of the actor box holding each point (0: none; later actors win ties)."""
    out = np.zeros(len(points), dtype=np.uint8)
    for tpl, (x, y, yaw) in zip(templates, poses, strict=True):
        near = np.flatnonzero(np.hypot(points[:, 0] - x, points[:, 1] - y) <= tpl.radius)
        if len(near) == 0:
            continue
        c, s = math.cos(yaw), math.sin(yaw)
        d = points[near, :2] - (x, y)
        local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], points[near, 2]], axis=1)
        inside = np.zeros(len(near), dtype=bool)
        for lo, hi in tpl.boxes:
            inside |= np.all((local >= lo) & (local < hi), axis=1)
        out[near[inside]] = tpl.class_id
    return out


def points_in_actors_reference(
    points: np.ndarray, templates: list[ActorTemplate], poses: np.ndarray
) -> np.ndarray:
    """Loop version of :func:`points_in_actors` through each box's world corners (for tests)."""
    out = np.zeros(len(points), dtype=np.uint8)
    for tpl, (x, y, yaw) in zip(templates, poses, strict=True):
        inv = np.linalg.inv(_pose_matrix(x, y, yaw))
        for n, p in enumerate(points):
            q = inv[:3, :3] @ p + inv[:3, 3]
            if any(np.all(q >= lo) and np.all(q < hi) for lo, hi in tpl.boxes):
                out[n] = tpl.class_id
    return out
