"""Furnishing recipes per room type, and the small objects that go on tops, shelves and floors.

A recipe places its key pieces first (a bedroom's bed, a living room's sofa and TV), then optional
ones; an item that does not fit is skipped. After the floor pieces, the room's walkability is
checked (:mod:`freespace`) and optional pieces are removed, newest first, until the doors connect.
Then small objects go on the remaining surfaces and floor, and pictures / wall TVs on the walls.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from gpocc_env.scenes.procedural import furniture as fu
from gpocc_env.scenes.procedural import objects as ob
from gpocc_env.scenes.procedural.config import GeneratorConfig
from gpocc_env.scenes.procedural.freespace import room_is_walkable
from gpocc_env.scenes.procedural.item import Item, ItemObject, Surface
from gpocc_env.scenes.procedural.layout import Layout, Opening, Rect, Room, RoomType, Wall, door_gap_rect
from gpocc_env.scenes.procedural.placement import Placement, RoomPlanner
from gpocc_env.scenes.procedural.primitives import yaw_transform

# How an item is placed: against any wall, beside the bed, against the wall facing the sofa, in front
# of the sofa, or free-standing (falling back to a wall).
PlaceHow = Literal["wall", "beside", "opposite", "front", "free"]


def _group(
    name: str, parts: list[tuple[ItemObject, np.ndarray]], height: float, surfaces: list[Surface]
) -> Item:
    """An item made of objects placed in a common frame, re-centred on its footprint."""
    moved = [o.transformed(t) for o, t in parts]
    lo = np.min([m.bounds[0] for o in moved for _, m in o.meshes], axis=0)
    hi = np.max([m.bounds[1] for o in moved for _, m in o.meshes], axis=0)
    cx, cy = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2
    shift = yaw_transform(0.0, (-cx, -cy, 0.0))
    moved = [o.transformed(shift) for o in moved]
    surfaces = [Surface(s.x0 - cx, s.y0 - cy, s.x1 - cx, s.y1 - cy, s.z, s.clearance) for s in surfaces]
    return Item(name, float(hi[0] - lo[0]), float(hi[1] - lo[1]), height, moved, surfaces)


def dining_set(rng: np.random.Generator, sections: int) -> Item:
    """A dining table (rectangular or round) with 2-6 chairs around it, facing it."""
    round_table = rng.random() < 0.3
    tab = fu.table(rng, "round" if round_table else "dining", sections)
    color = None if rng.random() < 0.3 else fu.chair(rng).objects[0].meshes[0][1].color
    parts: list[tuple[ItemObject, np.ndarray]] = [(tab.objects[0], np.eye(4))]
    spots: list[tuple[float, float, float]] = []  # (x, y, yaw) of chair centres
    w, d = tab.width, tab.depth
    tuck = 0.12
    if round_table:
        n = int(rng.integers(2, 5))
        for k in range(n):
            a = 2 * math.pi * k / n
            yaw = (round(a / (math.pi / 2)) % 4) * math.pi / 2  # quarter turns only
            ux, uy = -math.sin(yaw), math.cos(yaw)  # chair's facing direction
            dist = w / 2 + 0.2
            spots.append((-ux * dist, -uy * dist, yaw))
        spots = list(dict.fromkeys(spots))
    else:
        per_side = max(1, min(3, int(w // 0.6)))
        for k in range(per_side):
            x = -w / 2 + (k + 0.5) * w / per_side
            spots.append((x, -d / 2 - 0.22 + tuck, 0.0))
            if rng.random() < 0.85:
                spots.append((x, d / 2 + 0.22 - tuck, math.pi))
        if rng.random() < 0.3:
            spots.append((-w / 2 - 0.22 + tuck, 0.0, -math.pi / 2))
    for x, y, yaw in spots:
        seat = fu.chair(rng, color=color)
        parts.append((seat.objects[0], yaw_transform(yaw, (x, y, 0.0))))
    return _group("dining_set", parts, tab.height + 0.5, tab.surfaces)


def desk_set(rng: np.random.Generator) -> Item:
    """A desk with a chair pulled up in front (+y) and a monitor near its back edge."""
    desk = fu.table(rng, "desk")
    seat = fu.chair(rng)
    screen = fu.monitor(rng)
    parts = [
        (desk.objects[0], np.eye(4)),
        (
            seat.objects[0],
            yaw_transform(math.pi, (float(rng.uniform(-0.2, 0.2)), desk.depth / 2 + 0.12, 0.0)),
        ),
        (screen, yaw_transform(0.0, (float(rng.uniform(-0.15, 0.15)), -desk.depth / 2 + 0.15, desk.height))),
    ]
    s = desk.surfaces[0]
    left = Surface(s.x0, s.y0, s.x0 + 0.3, s.y1, s.z, s.clearance)
    right = Surface(s.x1 - 0.3, s.y0, s.x1, s.y1, s.z, s.clearance)
    item = _group("desk_set", parts, desk.height, [left, right])
    return item


def _recipe(
    room_type: RoomType, rng: np.random.Generator, sections: int
) -> list[tuple[PlaceHow, Item, bool]]:
    """``(how, item, essential)`` in placement order; ``how`` is ``wall``, ``free`` or ``beside``."""
    r = rng.random
    plan: list[tuple[PlaceHow, Item, bool]] = []
    if room_type in ("bedroom", "studio"):
        plan.append(("wall", fu.bed(rng), True))
        plan.append(("beside", fu.storage(rng, "nightstand"), False))
        if r() < 0.5:
            plan.append(("beside", fu.storage(rng, "nightstand"), False))
        plan.append(("wall", fu.storage(rng, "wardrobe" if r() < 0.6 else "dresser"), room_type == "bedroom"))
    if room_type in ("living", "studio"):
        plan.append(("wall", fu.sofa(rng), True))
        plan.append(("front", fu.table(rng, "coffee", sections), False))
        plan.append(("opposite" if r() < 0.8 else "wall", fu.tv_on_stand(rng), room_type == "living"))
        if r() < 0.5:
            plan.append(("free" if r() < 0.5 else "wall", fu.armchair(rng), False))
    if room_type in ("dining", "studio"):
        plan.append(("free", dining_set(rng, sections), room_type == "dining"))
        plan.append(("wall", fu.storage(rng, "cabinet"), room_type == "dining"))
    if room_type == "office" or (room_type in ("bedroom", "studio") and r() < 0.35):
        plan.append(("wall", desk_set(rng), room_type == "office"))
    if room_type in ("living", "office", "studio", "dining") or r() < 0.4:
        plan.append(("wall", fu.bookshelf(rng), room_type == "office"))
    if room_type == "office" and r() < 0.6:
        plan.append(("wall", fu.storage(rng, "cabinet"), False))
    if r() < 0.4:
        plan.append(("wall", fu.bookshelf(rng) if r() < 0.5 else fu.storage(rng, "cabinet"), False))
    return plan


def _place(
    planner: RoomPlanner, rng: np.random.Generator, how: PlaceHow, item: Item, anchors: dict[str, Placement]
) -> bool:
    placement = None
    if how == "beside" and "bed" in anchors:
        placement = planner.try_beside(rng, item, anchors["bed"])
    elif how == "opposite" and "sofa" in anchors:
        placement = planner.try_against_wall(rng, item, sides=[(anchors["sofa"].side + 2) % 4])
    elif how == "front" and "sofa" in anchors:
        sofa = anchors["sofa"]
        s = sofa.rect
        reach = 0.45 + item.depth + 0.3
        near = {
            0: Rect(s.x0, s.y1, s.x1, s.y1 + reach),
            2: Rect(s.x0, s.y0 - reach, s.x1, s.y0),
            1: Rect(s.x0 - reach, s.y0, s.x0, s.y1),
            3: Rect(s.x1, s.y0, s.x1 + reach, s.y1),
        }[sofa.side]
        placement = planner.try_free(rng, item, margin=0.3, near=near)
    elif how == "free":
        placement = planner.try_free(rng, item, margin=0.6)
        if placement is None and item.name == "dining_set":
            placement = planner.try_against_wall(rng, item)
    if placement is None and how in ("wall", "opposite", "free"):
        placement = planner.try_against_wall(rng, item)
    if placement is None:
        return False
    planner.commit(item, placement)
    anchors.setdefault(item.name, placement)
    return True


def _fill_surfaces(
    planner: RoomPlanner, rng: np.random.Generator, config: GeneratorConfig
) -> list[ItemObject]:
    out = []
    for s in planner.surfaces():
        count = int(rng.integers(0, config.max_small_objects_per_surface + 1))
        taken: list[Rect] = []
        for _ in range(count * 3):
            if len(taken) >= count:
                break
            width = min(s.x1 - s.x0, s.y1 - s.y0)
            obj = ob.surface_object(rng, width, s.clearance, config.cylinder_sections)
            if obj is None:
                break
            w, d, _ = ob.footprint_of(obj)
            quarter = int(rng.integers(4))
            yaw = quarter * math.pi / 2
            sx, sy = (d, w) if quarter % 2 else (w, d)
            if sx > s.x1 - s.x0 or sy > s.y1 - s.y0:
                continue
            cx = float(rng.uniform(s.x0 + sx / 2, s.x1 - sx / 2))
            cy = float(rng.uniform(s.y0 + sy / 2, s.y1 - sy / 2))
            rect = Rect(cx - sx / 2, cy - sy / 2, cx + sx / 2, cy + sy / 2)
            if any(rect.overlaps(t, 0.02) for t in taken):
                continue
            taken.append(rect)
            out.append(obj.transformed(yaw_transform(yaw, (cx, cy, s.z))))
    return out


def furnish_room(
    rng: np.random.Generator, room: Room, layout: Layout, config: GeneratorConfig
) -> tuple[list[ItemObject], list[Rect]]:
    """Furnish one room; returns its objects (world frame) and the floor footprints of its furniture."""
    planner = RoomPlanner.for_room(room, layout, config)
    sections = config.cylinder_sections
    anchors: dict[str, Placement] = {}
    for how, item, essential in _recipe(room.room_type, rng, sections):
        if _place(planner, rng, how, item, anchors) and essential:
            planner.used[-1].removable = False
    lo, hi = config.floor_objects
    for _ in range(int(rng.integers(lo, hi + 1))):
        thing = ob.floor_object(rng, sections)
        w, d, h = ob.footprint_of(thing)
        item = Item(thing.name, w, d, h, [thing.transformed(np.eye(4))])
        placement = planner.try_against_wall(rng, item) or planner.try_free(rng, item, margin=0.3)
        if placement is not None:
            planner.commit(item, placement)
    gaps = [
        door_gap_rect(w, o, config.wall_thickness) for w, o in layout.doors() if _touches(room.rect, w, o)
    ]
    while not room_is_walkable(planner.interior, gaps, planner.obstacles(), config.agent_radius):
        if not planner.remove_last_removable():
            break
    small = _fill_surfaces(planner, rng, config)
    _hang_wall_things(planner, rng, room)
    return planner.objects() + small, planner.obstacles()


def _touches(rect: Rect, wall: Wall, opening: Opening) -> bool:
    """Whether a door on ``wall`` opens into the room ``rect``."""
    if wall.axis == 0:
        return wall.coord in (rect.y0, rect.y1) and rect.x0 <= opening.u0 and opening.u1 <= rect.x1
    return wall.coord in (rect.x0, rect.x1) and rect.y0 <= opening.u0 and opening.u1 <= rect.y1


def _hang_wall_things(planner: RoomPlanner, rng: np.random.Generator, room: Room) -> None:
    """Pictures, and a wall-mounted TV in rooms that have none standing."""
    has_tv = any(o.class_id == 9 for o in planner.objects())
    if not has_tv and (room.room_type in ("bedroom", "living") and rng.random() < 0.5):
        screen = fu.tv(rng, wall_mounted=True)
        w, _, h = ob.footprint_of(screen)
        planner.try_on_wall(rng, screen, w, float(rng.uniform(0.9, 1.3)), h)
    for _ in range(int(rng.integers(0, 3))):
        frame, w, h = ob.picture(rng)
        planner.try_on_wall(rng, frame, w, float(rng.uniform(1.2, 1.6)), h)
