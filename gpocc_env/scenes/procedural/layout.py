"""Room layouts: 1 to 4 rectangular rooms cut from one footprint, joined by door openings.

A layout is a guillotine partition of a rectangular footprint (world xy, metres): every cut is an
interior wall spanning the piece it splits, and every cut gets one door between a room on each side,
so all rooms are connected (by induction over the cuts). Outside walls get windows. Coordinates of a
room are its wall centre lines; its walkable interior is that rectangle shrunk by half a wall.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from gpocc_env.scenes.procedural.config import GeneratorConfig

Axis = Literal[0, 1]  # 0: the wall runs along x (constant y); 1: the wall runs along y (constant x)
RoomType = Literal["studio", "living", "bedroom", "dining", "office"]
OpeningKind = Literal["door", "window"]

_DOOR_END_MARGIN = 0.3  # metres kept between a door and the wall's ends (room corners)


@dataclass(frozen=True)
class Rect:
    """Axis-aligned rectangle ``[x0, x1] x [y0, y1]`` in world xy."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def size(self) -> tuple[float, float]:
        return (self.x1 - self.x0, self.y1 - self.y0)

    def shrunk(self, margin: float) -> Rect:
        return Rect(self.x0 + margin, self.y0 + margin, self.x1 - margin, self.y1 - margin)

    def overlaps(self, other: Rect, gap: float = 0.0) -> bool:
        return not (
            self.x1 + gap <= other.x0
            or other.x1 + gap <= self.x0
            or self.y1 + gap <= other.y0
            or other.y1 + gap <= self.y0
        )

    def inside(self, other: Rect) -> bool:
        return self.x0 >= other.x0 and self.y0 >= other.y0 and self.x1 <= other.x1 and self.y1 <= other.y1

    def polygon(self) -> np.ndarray:
        """``[4, 2]`` counter-clockwise corners."""
        return np.array([[self.x0, self.y0], [self.x1, self.y0], [self.x1, self.y1], [self.x0, self.y1]])


@dataclass(frozen=True)
class Opening:
    """A hole in a wall: ``[u0, u1]`` along the wall (world coordinate), ``[z0, z1]`` in height."""

    kind: OpeningKind
    u0: float
    u1: float
    z0: float
    z1: float


@dataclass
class Wall:
    """A straight wall on the line ``coord`` (y if ``axis == 0``, else x) from ``start`` to ``end``."""

    axis: Axis
    coord: float
    start: float
    end: float
    outside: bool
    openings: list[Opening] = field(default_factory=list)


@dataclass
class Room:
    """One room: wall centre-line rectangle, type, and index in the layout."""

    index: int
    rect: Rect
    room_type: RoomType = "studio"


@dataclass
class Layout:
    """Rooms, walls (with door / window openings) and the ceiling height of one scene."""

    rooms: list[Room]
    walls: list[Wall]
    height: float
    footprint: Rect

    def doors(self) -> list[tuple[Wall, Opening]]:
        return [(w, o) for w in self.walls for o in w.openings if o.kind == "door"]

    def windows(self) -> list[tuple[Wall, Opening]]:
        return [(w, o) for w in self.walls for o in w.openings if o.kind == "window"]


def _leaf_ok(rect: Rect, config: GeneratorConfig) -> bool:
    return min(rect.size) >= config.min_room_side and max(rect.size) <= config.max_room_side


def _guillotine(
    rng: np.random.Generator,
    rect: Rect,
    n: int,
    cuts: list[tuple[Axis, float, Rect, list[int], list[int]]],
    leaves: list[Rect],
) -> list[int]:
    """Split ``rect`` into ``n`` rooms, appending leaves and cuts; returns the leaf indices made."""
    if n == 1:
        leaves.append(rect)
        return [len(leaves) - 1]
    n1 = n // 2 if n == 4 else int(rng.integers(1, n))
    w, d = rect.size
    # Cut across the longer side most of the time (rooms stay compact).
    split_x = (w >= d) if rng.random() < 0.85 else (w < d)
    frac = float(np.clip(n1 / n + rng.uniform(-0.12, 0.12), 0.2, 0.8))
    if split_x:  # the cut is a wall along y at x = c
        c = rect.x0 + frac * w
        first, second = Rect(rect.x0, rect.y0, c, rect.y1), Rect(c, rect.y0, rect.x1, rect.y1)
        axis: Axis = 1
    else:  # the cut is a wall along x at y = c
        c = rect.y0 + frac * d
        first, second = Rect(rect.x0, rect.y0, rect.x1, c), Rect(rect.x0, c, rect.x1, rect.y1)
        axis = 0
    a = _guillotine(rng, first, n1, cuts, leaves)
    b = _guillotine(rng, second, n - n1, cuts, leaves)
    cuts.append((axis, float(c), rect, a, b))
    return a + b


def _footprint(rng: np.random.Generator, n: int, config: GeneratorConfig) -> tuple[float, float]:
    if n == 1:
        return float(rng.uniform(*config.single_room_width)), float(rng.uniform(*config.single_room_depth))
    lo = config.min_room_side
    long_range = {2: (2 * lo + 0.2, 12.0), 3: (2 * lo + 0.5, 12.0), 4: (2 * lo + 0.5, 12.0)}[n]
    short_range = {2: (lo, 6.0), 3: (lo + 1.5, 9.0), 4: (2 * lo + 0.2, 10.0)}[n]
    long_side = float(rng.uniform(*long_range))
    short_side = float(rng.uniform(*short_range))
    return (long_side, short_side) if rng.random() < 0.5 else (short_side, long_side)


def _door_for_cut(
    rng: np.random.Generator,
    axis: Axis,
    c: float,
    leaves: list[Rect],
    a: list[int],
    b: list[int],
    config: GeneratorConfig,
) -> Opening | None:
    """One door on the cut line where a room of ``a`` and one of ``b`` share the most wall (None: no room)."""
    best: tuple[float, float, float] | None = None
    for i in a:
        for j in b:
            ra, rb = leaves[i], leaves[j]
            if axis == 1:  # line x = c: ranges along y
                touch = abs(ra.x1 - c) < 1e-9 and abs(rb.x0 - c) < 1e-9
                lo, hi = max(ra.y0, rb.y0), min(ra.y1, rb.y1)
            else:
                touch = abs(ra.y1 - c) < 1e-9 and abs(rb.y0 - c) < 1e-9
                lo, hi = max(ra.x0, rb.x0), min(ra.x1, rb.x1)
            if touch and (best is None or hi - lo > best[0]):
                best = (hi - lo, lo, hi)
    if best is None:
        raise RuntimeError("layout: a cut has no rooms touching it on both sides (bug)")
    _, lo, hi = best
    width = min(float(rng.uniform(*config.door_width)), hi - lo - 2 * _DOOR_END_MARGIN)
    if width < config.door_width[0]:
        return None
    u0 = float(rng.uniform(lo + _DOOR_END_MARGIN, hi - _DOOR_END_MARGIN - width))
    return Opening("door", u0, u0 + width, 0.0, config.door_height)


def _add_windows(rng: np.random.Generator, layout: Layout, config: GeneratorConfig) -> None:
    """Windows on outside walls, one per room side on the footprint with probability; at least one."""
    fp = layout.footprint
    candidates: list[tuple[Wall, float, float]] = []
    for room in layout.rooms:
        r = room.rect
        for wall in layout.walls:
            if not wall.outside:
                continue
            if wall.axis == 0 and wall.coord in (r.y0, r.y1) and wall.coord in (fp.y0, fp.y1):
                candidates.append((wall, r.x0, r.x1))
            elif wall.axis == 1 and wall.coord in (r.x0, r.x1) and wall.coord in (fp.x0, fp.x1):
                candidates.append((wall, r.y0, r.y1))
    placed = 0
    for wall, lo, hi in candidates:
        if hi - lo < 2.0 or rng.random() >= config.window_probability:
            continue
        _place_window(rng, wall, lo, hi, layout.height, config)
        placed += 1
    if placed == 0 and candidates:
        wall, lo, hi = max(candidates, key=lambda c: c[2] - c[1])
        _place_window(rng, wall, lo, hi, layout.height, config)


def _place_window(
    rng: np.random.Generator, wall: Wall, lo: float, hi: float, height: float, config: GeneratorConfig
) -> None:
    width = min(float(rng.uniform(*config.window_width)), hi - lo - 0.8)
    u0 = float(rng.uniform(lo + 0.4, hi - 0.4 - width))
    sill = float(rng.uniform(*config.window_sill))
    top = min(sill + float(rng.uniform(*config.window_height)), height - 0.2)
    wall.openings.append(Opening("window", u0, u0 + width, sill, top))


def _assign_room_types(rng: np.random.Generator, rooms: list[Room]) -> None:
    if len(rooms) == 1:
        rooms[0].room_type = "studio"
        return
    # The biggest room is the living room; the others cycle through a shuffled list of types.
    order = sorted(range(len(rooms)), key=lambda i: -rooms[i].rect.size[0] * rooms[i].rect.size[1])
    others: list[RoomType] = ["bedroom", "dining", "office"]
    others = [others[i] for i in rng.permutation(len(others))]
    rooms[order[0]].room_type = "living"
    for k, i in enumerate(order[1:]):
        rooms[i].room_type = "bedroom" if k == 0 else others[(k - 1) % len(others)]


def sample_layout(rng: np.random.Generator, config: GeneratorConfig) -> Layout:
    """Draw a layout: room count, footprint, guillotine cuts (rejection-sampled), doors and windows."""
    n = int(rng.choice(4, p=np.asarray(config.room_count_weights) / sum(config.room_count_weights))) + 1
    height = float(rng.uniform(*config.height))
    for _ in range(64):
        w, d = _footprint(rng, n, config)
        footprint = Rect(0.0, 0.0, w, d)
        cuts: list[tuple[Axis, float, Rect, list[int], list[int]]] = []
        leaves: list[Rect] = []
        _guillotine(rng, footprint, n, cuts, leaves)
        if n > 1 and not all(_leaf_ok(r, config) for r in leaves):
            continue
        doors = [_door_for_cut(rng, axis, c, leaves, a, b, config) for axis, c, _, a, b in cuts]
        if all(door is not None for door in doors):
            break
    else:  # fall back to a row of equal rooms, always valid
        side = config.min_room_side + 0.5
        footprint = Rect(0.0, 0.0, n * side, side + 0.5)
        leaves = [Rect(i * side, 0.0, (i + 1) * side, side + 0.5) for i in range(n)]
        cuts = [(1, (i + 1) * side, footprint, [i], [i + 1]) for i in range(n - 1)]
        doors = [Opening("door", 0.5, 0.5 + config.door_width[0], 0.0, config.door_height) for _ in cuts]
    fp = footprint
    walls = [
        Wall(0, fp.y0, fp.x0, fp.x1, True),
        Wall(1, fp.x1, fp.y0, fp.y1, True),
        Wall(0, fp.y1, fp.x0, fp.x1, True),
        Wall(1, fp.x0, fp.y0, fp.y1, True),
    ]
    for (axis, c, piece, _, _), door in zip(cuts, doors, strict=True):
        start, end = (piece.x0, piece.x1) if axis == 0 else (piece.y0, piece.y1)
        walls.append(Wall(axis, c, start, end, False, [door]))
    rooms = [Room(i, r) for i, r in enumerate(leaves)]
    _assign_room_types(rng, rooms)
    layout = Layout(rooms=rooms, walls=walls, height=height, footprint=footprint)
    _add_windows(rng, layout, config)
    for wall in layout.walls:
        wall.openings.sort(key=lambda o: o.u0)
    return layout


def door_gap_rect(wall: Wall, opening: Opening, thickness: float, reach: float = 0.05) -> Rect:
    """Floor rectangle of a door opening, reaching ``reach`` into the rooms on both sides."""
    half = thickness / 2 + reach
    if wall.axis == 0:
        return Rect(opening.u0, wall.coord - half, opening.u1, wall.coord + half)
    return Rect(wall.coord - half, opening.u0, wall.coord + half, opening.u1)
