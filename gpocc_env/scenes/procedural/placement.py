"""Placing items in one room: against walls, beside another item, free-standing, on walls, on tops.

Items turn by quarter turns only, so every footprint is an axis-aligned rectangle in world xy and
overlap tests are exact. A room keeps the rectangles it has given out, the furniture-free zones in
front of its doors, and per wall side the height intervals already used along it (doors, windows,
tall furniture, wall-mounted things) so that a wardrobe never covers a window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from gpocc_env.scenes.procedural.config import GeneratorConfig
from gpocc_env.scenes.procedural.item import Item, ItemObject, Surface
from gpocc_env.scenes.procedural.layout import Layout, Rect, Room
from gpocc_env.scenes.procedural.primitives import rotated_footprint, yaw_transform

Side = Literal[0, 1, 2, 3]  # 0: wall at y = y0 (items face +y), 1: x = x1 (face -x), 2: y = y1, 3: x = x0
SIDE_YAW: dict[int, float] = {0: 0.0, 1: math.pi / 2, 2: math.pi, 3: -math.pi / 2}
_WALL_GAP = 0.02  # between a wall and the back of an item against it
_ITEM_GAP = 0.05  # between two items


@dataclass(frozen=True)
class Placement:
    """Where an item went: its world footprint, quarter-turn yaw and ``[4, 4]`` local-to-world transform."""

    rect: Rect
    yaw: float
    transform: np.ndarray
    side: int | None = None


@dataclass
class _Used:
    rect: Rect
    removable: bool
    objects: list[ItemObject]
    surfaces: list[Surface]


@dataclass
class RoomPlanner:
    """Free-space bookkeeping of one room while it is furnished.

    Attributes:
        room: The room.
        interior: Walkable interior (wall centre lines shrunk by half a wall).
        keepout: Furniture-free rectangles (in front of doors).
        wall_used: Per side, ``(u0, u1, z0, z1)`` intervals already taken along that wall.
        used: The placed items' footprints and world-frame objects, in placement order.
    """

    room: Room
    interior: Rect
    keepout: list[Rect] = field(default_factory=list)
    wall_used: dict[int, list[tuple[float, float, float, float]]] = field(default_factory=dict)
    used: list[_Used] = field(default_factory=list)
    wall_objects: list[ItemObject] = field(default_factory=list)

    @classmethod
    def for_room(cls, room: Room, layout: Layout, config: GeneratorConfig) -> RoomPlanner:
        inner = room.rect.shrunk(config.wall_thickness / 2)
        planner = cls(room, inner, wall_used={s: [] for s in range(4)})
        r = room.rect
        for wall in layout.walls:
            for side, line, lo, hi in (
                (0, r.y0, r.x0, r.x1),
                (2, r.y1, r.x0, r.x1),
                (1, r.x1, r.y0, r.y1),
                (3, r.x0, r.y0, r.y1),
            ):
                if (wall.axis == 0) != (side in (0, 2)) or abs(wall.coord - line) > 1e-9:
                    continue
                for o in wall.openings:
                    if o.u1 <= lo or o.u0 >= hi:
                        continue
                    planner.wall_used[side].append((o.u0, o.u1, o.z0, o.z1))
                    if o.kind == "door":
                        planner.keepout.append(
                            planner._front_zone(side, o.u0 - 0.1, o.u1 + 0.1, config.door_clearance)
                        )
        return planner

    def _front_zone(self, side: int, u0: float, u1: float, depth: float) -> Rect:
        i = self.interior
        if side == 0:
            return Rect(u0, i.y0, u1, i.y0 + depth)
        if side == 2:
            return Rect(u0, i.y1 - depth, u1, i.y1)
        if side == 1:
            return Rect(i.x1 - depth, u0, i.x1, u1)
        return Rect(i.x0, u0, i.x0 + depth, u1)

    def side_range(self, side: int) -> tuple[float, float]:
        i = self.interior
        return (i.x0, i.x1) if side in (0, 2) else (i.y0, i.y1)

    def _free(self, rect: Rect) -> bool:
        if not rect.inside(self.interior):
            return False
        if any(rect.overlaps(k) for k in self.keepout):
            return False
        return not any(rect.overlaps(u.rect, _ITEM_GAP) for u in self.used)

    def _wall_free(self, side: int, u0: float, u1: float, z0: float, z1: float) -> bool:
        return all(b <= u0 or a >= u1 or zb <= z0 or za >= z1 for a, b, za, zb in self.wall_used[side])

    def _against(self, item: Item, side: int, u: float) -> Placement:
        i = self.interior
        sx, sy = rotated_footprint(item.width, item.depth, SIDE_YAW[side])
        off = _WALL_GAP + item.depth / 2
        cx, cy = {0: (u, i.y0 + off), 1: (i.x1 - off, u), 2: (u, i.y1 - off), 3: (i.x0 + off, u)}[side]
        rect = Rect(cx - sx / 2, cy - sy / 2, cx + sx / 2, cy + sy / 2)
        return Placement(rect, SIDE_YAW[side], yaw_transform(SIDE_YAW[side], (cx, cy, 0.0)), side)

    def try_against_wall(
        self, rng: np.random.Generator, item: Item, sides: list[int] | None = None, tries: int = 24
    ) -> Placement | None:
        """Back of ``item`` against a wall (a random one of ``sides``), clear of doors and windows."""
        sides = [0, 1, 2, 3] if sides is None else sides
        for _ in range(tries):
            side = sides[int(rng.integers(len(sides)))]
            lo, hi = self.side_range(side)
            if hi - lo < item.width + 0.02:
                continue
            u = float(rng.uniform(lo + item.width / 2 + 0.01, hi - item.width / 2 - 0.01))
            if not self._wall_free(side, u - item.width / 2, u + item.width / 2, 0.0, item.height):
                continue
            placement = self._against(item, side, u)
            if self._free(placement.rect):
                return placement
        return None

    def try_beside(self, rng: np.random.Generator, item: Item, anchor: Placement) -> Placement | None:
        """Against the same wall as ``anchor``, touching its left or right end (nightstands by a bed)."""
        if anchor.side is None:
            return None
        lo, hi = (
            (anchor.rect.x0, anchor.rect.x1) if anchor.side in (0, 2) else (anchor.rect.y0, anchor.rect.y1)
        )
        ends = [lo - _ITEM_GAP - item.width / 2, hi + _ITEM_GAP + item.width / 2]
        if rng.random() < 0.5:
            ends.reverse()
        for u in ends:
            if not self._wall_free(anchor.side, u - item.width / 2, u + item.width / 2, 0.0, item.height):
                continue
            placement = self._against(item, anchor.side, u)
            if self._free(placement.rect):
                return placement
        return None

    def try_free(
        self, rng: np.random.Generator, item: Item, margin: float, tries: int = 24, near: Rect | None = None
    ) -> Placement | None:
        """Free-standing with ``margin`` of clearance all round (inside ``near`` if given)."""
        region = self.interior if near is None else near
        for _ in range(tries):
            yaw = SIDE_YAW[int(rng.integers(4))]
            sx, sy = rotated_footprint(item.width, item.depth, yaw)
            x_lo, x_hi = region.x0 + margin + sx / 2, region.x1 - margin - sx / 2
            y_lo, y_hi = region.y0 + margin + sy / 2, region.y1 - margin - sy / 2
            if x_lo > x_hi or y_lo > y_hi:
                continue
            cx, cy = float(rng.uniform(x_lo, x_hi)), float(rng.uniform(y_lo, y_hi))
            rect = Rect(cx - sx / 2, cy - sy / 2, cx + sx / 2, cy + sy / 2)
            grown = Rect(rect.x0 - margin, rect.y0 - margin, rect.x1 + margin, rect.y1 + margin)
            if grown.inside(self.interior) and self._free(grown):
                return Placement(rect, yaw, yaw_transform(yaw, (cx, cy, 0.0)))
        return None

    def commit(self, item: Item, placement: Placement, removable: bool = True) -> list[ItemObject]:
        """Record ``item`` at ``placement``; returns its objects in the world frame."""
        objects = [o.transformed(placement.transform) for o in item.objects]
        self.used.append(_Used(placement.rect, removable, objects, self.world_surfaces(item, placement)))
        if placement.side is not None:
            r = placement.rect
            u0, u1 = (r.x0, r.x1) if placement.side in (0, 2) else (r.y0, r.y1)
            self.wall_used[placement.side].append((u0, u1, 0.0, item.height))
        return objects

    def try_on_wall(
        self,
        rng: np.random.Generator,
        obj: ItemObject,
        width: float,
        z0: float,
        height: float,
        sides: list[int] | None = None,
        tries: int = 16,
    ) -> ItemObject | None:
        """Hang ``obj`` (back at local y = 0, bottom at z = 0) on a wall with its bottom at ``z0``."""
        sides = [0, 1, 2, 3] if sides is None else sides
        i = self.interior
        for _ in range(tries):
            side = sides[int(rng.integers(len(sides)))]
            lo, hi = self.side_range(side)
            if hi - lo < width + 0.4:
                continue
            u = float(rng.uniform(lo + width / 2 + 0.2, hi - width / 2 - 0.2))
            if not self._wall_free(
                side, u - width / 2 - 0.05, u + width / 2 + 0.05, z0 - 0.05, z0 + height + 0.05
            ):
                continue
            x, y = {0: (u, i.y0), 1: (i.x1, u), 2: (u, i.y1), 3: (i.x0, u)}[side]
            self.wall_used[side].append((u - width / 2, u + width / 2, z0, z0 + height))
            placed = obj.transformed(yaw_transform(SIDE_YAW[side], (x, y, z0)))
            self.wall_objects.append(placed)
            return placed
        return None

    def world_surfaces(self, item: Item, placement: Placement) -> list[Surface]:
        """The item's surfaces moved to the world frame (quarter turns keep them axis-aligned)."""
        out = []
        for s in item.surfaces:
            corners = np.array([[s.x0, s.y0, s.z, 1.0], [s.x1, s.y1, s.z, 1.0]]) @ placement.transform.T
            lo, hi = corners.min(axis=0), corners.max(axis=0)
            out.append(Surface(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]), s.z, s.clearance))
        return out

    def remove_last_removable(self) -> bool:
        """Drop the most recently placed removable item (to reopen a blocked path); False if none."""
        for k in range(len(self.used) - 1, -1, -1):
            if self.used[k].removable:
                del self.used[k]
                return True
        return False

    def surfaces(self) -> list[Surface]:
        """World-frame surfaces of the items still placed."""
        return [s for u in self.used for s in u.surfaces]

    def obstacles(self) -> list[Rect]:
        return [u.rect for u in self.used]

    def objects(self) -> list[ItemObject]:
        return [o for u in self.used for o in u.objects] + self.wall_objects
