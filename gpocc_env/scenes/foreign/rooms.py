"""The foreign rooms: five hand-built scenes in a style the procedural generator never makes.

Each room is written in its own local frame (floor at z = 0, centred on the origin) and then
turned and moved as a whole, so several have walls at angles no generated room has. The rooms
differ from the generator's in shape (octagon, hexagon, pentagon, turned rectangles), in
furniture (round tables, capsule sofas, stools, pedestal chairs, pendant lamps, wall screens) and
in look (plain greys, dark walls, pastel, no textures).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import trimesh

from gpocc_env.core.classes import ClassId as C
from gpocc_env.scenes.foreign.shapes import (
    Opening,
    RoomBuilder,
    box,
    capsule_x,
    cylinder,
    prism,
    regular_polygon,
    rotated_rectangle,
    sphere,
    wall_segment,
)
from gpocc_env.scenes.scene import SemanticScene

WALL_T = 0.12  # wall thickness, metres (the generator's is 0.1)
SLAB_T = 0.1


def _shell(
    b: RoomBuilder,
    polygon: np.ndarray,  # [M, 2] interior, counter-clockwise, local frame
    height: float,
    colors: dict[str, tuple[int, int, int]],
    openings: dict[int, tuple[Opening, ...]],
) -> None:
    """Floor, ceiling and one wall per polygon edge (inner face on the edge), with openings per edge."""
    b.add("floor", int(C.FLOOR), "shell", [prism(polygon, -SLAB_T, 0.0)], colors["floor"])
    b.add("ceiling", int(C.CEILING), "shell", [prism(polygon, height, height + SLAB_T)], colors["ceiling"])
    m = len(polygon)
    for i in range(m):
        p, q = polygon[i], polygon[(i + 1) % m]
        d = (q - p) / np.linalg.norm(q - p)
        normal = np.array([d[1], -d[0]])  # outward for a counter-clockwise polygon
        a = p + normal * WALL_T / 2 - d * WALL_T
        e = q + normal * WALL_T / 2 + d * WALL_T
        shifted = tuple(
            Opening(o.u0 + WALL_T, o.u1 + WALL_T, o.z0, o.z1, o.window) for o in openings.get(i, ())
        )
        walls, panes = wall_segment(a, e, height, WALL_T, shifted)
        b.add(f"wall{i}", int(C.WALL), "shell", walls, colors["wall"])
        for k, pane in enumerate(panes):
            b.add(f"window{i}.{k}", int(C.WINDOW), "shell", [pane], colors.get("window", (170, 200, 220)))


def _window(u0: float, width: float, sill: float = 0.8, top: float = 2.0) -> Opening:
    return Opening(u0, u0 + width, sill, top, True)


def _stool(b: RoomBuilder, xy: tuple[float, float], rgb: tuple[int, int, int], seat: float = 0.45) -> None:
    b.add(
        "stool",
        int(C.CHAIR),
        "solid",
        [
            cylinder(xy, 0.19, seat - 0.05, seat),
            cylinder(xy, 0.035, 0.0, seat - 0.05, 10),
            cylinder(xy, 0.16, 0.0, 0.03),
        ],
        rgb,
    )


def _pedestal_chair(b: RoomBuilder, xy: tuple[float, float], yaw: float, rgb: tuple[int, int, int]) -> None:
    back = np.array(xy) - 0.22 * np.array([math.cos(yaw), math.sin(yaw)])
    b.add(
        "office_chair",
        int(C.CHAIR),
        "solid",
        [
            cylinder(xy, 0.24, 0.42, 0.5),
            cylinder(xy, 0.03, 0.05, 0.42, 10),
            cylinder(xy, 0.28, 0.0, 0.05),
            box((back[0], back[1], 0.8), (0.06, 0.42, 0.5), yaw),
        ],
        rgb,
    )


def _round_table(b: RoomBuilder, xy: tuple[float, float], radius: float, rgb: tuple[int, int, int]) -> None:
    b.add(
        "round_table",
        int(C.TABLE),
        "solid",
        [
            cylinder(xy, radius, 0.7, 0.75, 28),
            cylinder(xy, 0.06, 0.04, 0.7, 12),
            cylinder(xy, 0.3, 0.0, 0.04, 20),
        ],
        rgb,
    )


def _capsule_sofa(
    b: RoomBuilder, xy: tuple[float, float], yaw: float, length: float, rgb: tuple[int, int, int]
) -> None:
    back = np.array(xy) - 0.32 * np.array([-math.sin(yaw), math.cos(yaw)])
    b.add(
        "capsule_sofa",
        int(C.SOFA),
        "solid",
        [
            capsule_x((xy[0], xy[1], 0.25), length, 0.25, yaw),
            capsule_x((back[0], back[1], 0.62), length, 0.17, yaw),
        ],
        rgb,
    )


def _lamp(b: RoomBuilder, xy: tuple[float, float], rgb: tuple[int, int, int]) -> None:
    b.add(
        "floor_lamp",
        int(C.OBJECTS),
        "solid",
        [
            cylinder(xy, 0.15, 0.0, 0.03),
            cylinder(xy, 0.02, 0.03, 1.45, 8),
            sphere((xy[0], xy[1], 1.55), 0.18),
        ],
        rgb,
    )


def _plant(b: RoomBuilder, xy: tuple[float, float]) -> None:
    b.add("plant_pot", int(C.OBJECTS), "solid", [cylinder(xy, 0.16, 0.0, 0.35, 14)], (150, 90, 60))
    b.add("plant", int(C.OBJECTS), "solid", [sphere((xy[0], xy[1], 0.62), 0.3)], (60, 120, 60))


def octagon_lounge() -> RoomBuilder:
    """An octagonal lounge in pastels: round table with stools, capsule sofa, TV on a cabinet, lamp."""
    b = RoomBuilder()
    poly = regular_polygon((0.0, 0.0), 3.2, 8, phase=math.pi / 8)
    _shell(
        b,
        poly,
        2.8,
        {"floor": (196, 170, 140), "ceiling": (240, 236, 228), "wall": (205, 225, 215)},
        {0: (_window(0.5, 1.4),), 2: (_window(0.4, 1.6),), 5: (_window(0.6, 1.2, 0.6, 2.2),)},
    )
    _round_table(b, (0.6, -0.6), 0.55, (230, 230, 220))
    for k in range(3):
        a = 2 * math.pi * k / 3 + 0.3
        _stool(b, (0.6 + 0.85 * math.cos(a), -0.6 + 0.85 * math.sin(a)), (220, 150, 160))
    _capsule_sofa(b, (-0.9, 2.0), math.pi, 2.0, (150, 170, 210))
    b.add(
        "tv_cabinet",
        int(C.FURNITURE),
        "solid",
        [box((2.2, 1.5, 0.25), (0.45, 1.4, 0.5), -math.pi / 4)],
        (190, 160, 120),
    )
    b.add("tv", int(C.TVS), "solid", [box((2.25, 1.55, 0.85), (0.06, 1.0, 0.6), -math.pi / 4)], (25, 25, 30))
    _lamp(b, (-2.3, -1.2), (240, 220, 170))
    _plant(b, (-1.0, -2.4))
    return b


def grey_bedroom() -> RoomBuilder:
    """A bedroom turned 25 degrees, everything plain grey: bed, nightstands, wardrobe, desk and chair."""
    b = RoomBuilder()
    poly = rotated_rectangle((0.0, 0.0), 4.4, 3.8, 0.0)
    g = {
        "floor": (120, 120, 120),
        "ceiling": (200, 200, 200),
        "wall": (165, 165, 165),
        "window": (140, 140, 140),
    }
    _shell(b, poly, 2.6, g, {1: (_window(1.2, 1.4),), 2: (Opening(3.2, 4.0, 0.0, 2.05, False),)})
    b.add(
        "bed",
        int(C.BED),
        "solid",
        [
            box((-1.0, -0.6, 0.2), (1.5, 2.0, 0.4)),
            box((-1.0, -0.6, 0.5), (1.45, 1.95, 0.2)),
            box((-1.0, -1.65, 0.55), (1.5, 0.08, 1.1)),
        ],
        (140, 140, 140),
    )
    for x in (-2.0, 0.0):
        b.add(
            "nightstand", int(C.FURNITURE), "solid", [box((x, -1.6, 0.27), (0.4, 0.4, 0.54))], (110, 110, 110)
        )
    b.add("wardrobe", int(C.FURNITURE), "solid", [box((1.8, -1.3, 1.0), (0.6, 1.1, 2.0))], (150, 150, 150))
    b.add(
        "desk",
        int(C.TABLE),
        "solid",
        [
            box((1.6, 1.4, 0.73), (1.2, 0.6, 0.04)),
            box((1.05, 1.4, 0.36), (0.04, 0.56, 0.7)),
            box((2.15, 1.4, 0.36), (0.04, 0.56, 0.7)),
        ],
        (135, 135, 135),
    )
    b.add(
        "chair",
        int(C.CHAIR),
        "solid",
        [box((1.6, 0.85, 0.45), (0.45, 0.45, 0.05)), box((1.6, 0.63, 0.7), (0.45, 0.04, 0.5))]
        + [box((1.6 + dx, 0.85 + dy, 0.21), (0.04, 0.04, 0.42)) for dx in (-0.2, 0.2) for dy in (-0.2, 0.2)],
        (100, 100, 100),
    )
    b.add("box", int(C.OBJECTS), "solid", [box((0.5, 0.9, 0.15), (0.4, 0.3, 0.3), 0.4)], (175, 175, 175))
    return b


def hex_kitchen() -> RoomBuilder:
    """A hexagonal kitchen with dark walls: island, counters, bar stools, fridge, pendant lamps."""
    b = RoomBuilder()
    poly = regular_polygon((0.0, 0.0), 3.0, 6)
    _shell(
        b,
        poly,
        3.0,
        {"floor": (90, 75, 65), "ceiling": (225, 225, 225), "wall": (55, 60, 72)},
        {1: (_window(0.6, 1.6, 1.0, 2.2),), 4: (Opening(1.0, 1.95, 0.0, 2.1, False),)},
    )
    b.add("island", int(C.TABLE), "solid", [box((0.0, -0.3, 0.45), (1.8, 0.8, 0.9), 0.0)], (220, 215, 205))
    for x in (-0.6, 0.0, 0.6):
        _stool(b, (x, 0.45), (200, 60, 50), seat=0.7)
    # counters along two edges (edge 5: from vertex 5 to 0; edge 0: from vertex 0 to 1)
    for i in (5, 0):
        p, q = poly[i], poly[(i + 1) % 6]
        mid, d = (p + q) / 2, (q - p) / np.linalg.norm(q - p)
        inward = np.array([-d[1], d[0]])
        c = mid + inward * 0.33
        b.add(
            "counter",
            int(C.FURNITURE),
            "solid",
            [box((c[0], c[1], 0.45), (2.2, 0.6, 0.9), math.atan2(d[1], d[0]))],
            (235, 235, 230),
        )
        top = mid + inward * 0.33
        b.add(
            "kettle",
            int(C.OBJECTS),
            "solid",
            [cylinder((top[0], top[1]), 0.09, 0.9, 1.12, 12)],
            (180, 40, 40),
        )
    f = poly[3] * 0.78
    b.add(
        "fridge",
        int(C.FURNITURE),
        "solid",
        [box((f[0], f[1], 0.95), (0.7, 0.7, 1.9), math.atan2(f[1], f[0]))],
        (200, 205, 210),
    )
    for x in (-0.5, 0.5):
        b.add(
            "pendant",
            int(C.OBJECTS),
            "solid",
            [sphere((x, -0.3, 2.2), 0.16), cylinder((x, -0.3), 0.01, 2.36, 3.0, 6)],
            (240, 200, 90),
        )
    b.add("bowl", int(C.OBJECTS), "solid", [sphere((0.2, -0.3, 0.98), 0.12)], (90, 160, 200))
    return b


def long_gallery() -> RoomBuilder:
    """A long, high gallery: benches, display tables, shelves, screens on the walls, a row of windows."""
    b = RoomBuilder()
    poly = rotated_rectangle((0.0, 0.0), 8.5, 2.8, 0.0)
    _shell(
        b,
        poly,
        3.6,
        {"floor": (150, 40, 45), "ceiling": (250, 250, 250), "wall": (245, 245, 240)},
        {0: tuple(_window(0.8 + 2.6 * k, 1.2, 1.0, 2.6) for k in range(3))},
    )
    for x in (-2.5, 1.5):
        b.add(
            "bench",
            int(C.SOFA),
            "solid",
            [box((x, -0.6, 0.22), (1.6, 0.5, 0.44)), box((x, -0.83, 0.6), (1.6, 0.06, 0.35))],
            (60, 60, 60),
        )
    for x in (-0.5, 3.2):
        b.add(
            "display_table",
            int(C.TABLE),
            "solid",
            [box((x, 0.5, 0.9), (0.9, 0.9, 0.05))]
            + [cylinder((x + dx, 0.5 + dy), 0.03, 0.0, 0.88, 8) for dx in (-0.4, 0.4) for dy in (-0.4, 0.4)],
            (200, 170, 90),
        )
        b.add("vase", int(C.OBJECTS), "solid", [cylinder((x, 0.5), 0.1, 0.93, 1.3, 14)], (40, 80, 160))
    shelf = [box((-3.7, 1.15, z), (0.9, 0.4, 0.03)) for z in (0.02, 0.5, 1.0, 1.5, 2.0)]
    shelf += [box((-3.7 + dx, 1.15, 1.01), (0.03, 0.4, 2.02)) for dx in (-0.45, 0.45)]
    b.add("shelf", int(C.FURNITURE), "solid", shelf, (110, 80, 50))
    for x in (-1.5, 2.3):
        b.add("screen", int(C.TVS), "solid", [box((x, 1.36, 1.7), (1.2, 0.05, 0.7))], (15, 15, 20))
    b.add("crate", int(C.OBJECTS), "solid", [box((3.8, -0.9, 0.2), (0.4, 0.4, 0.4), 0.3)], (160, 130, 90))
    return b


def pentagon_office() -> RoomBuilder:
    """A pentagonal office: two desks with monitors, pedestal chairs, a bookcase, a capsule sofa."""
    b = RoomBuilder()
    poly = regular_polygon((0.0, 0.0), 3.4, 5, phase=math.pi / 2)
    _shell(
        b,
        poly,
        2.7,
        {"floor": (170, 175, 180), "ceiling": (235, 235, 240), "wall": (235, 215, 170)},
        {1: (_window(0.8, 1.8),), 3: (_window(1.0, 1.2),)},
    )
    for (x, y), yaw in (((-1.2, -1.2), 0.3), ((1.2, -1.1), -0.4)):
        d = np.array([math.cos(yaw), math.sin(yaw)])
        b.add(
            "desk",
            int(C.TABLE),
            "solid",
            [box((x, y, 0.74), (1.3, 0.7, 0.04), yaw)]
            + [
                box(
                    (x + sx * 0.6 * d[0] - sy * 0.3 * d[1], y + sx * 0.6 * d[1] + sy * 0.3 * d[0], 0.36),
                    (0.04, 0.04, 0.72),
                    yaw,
                )
                for sx in (-1, 1)
                for sy in (-1, 1)
            ],
            (240, 240, 240),
        )
        back = np.array([x, y]) - 0.2 * np.array([-d[1], d[0]])
        b.add(
            "monitor",
            int(C.TVS),
            "solid",
            [box((back[0], back[1], 1.0), (0.6, 0.04, 0.38), yaw)],
            (20, 20, 20),
        )
        seat = np.array([x, y]) + 0.65 * np.array([-d[1], d[0]])
        _pedestal_chair(b, (seat[0], seat[1]), yaw + math.pi / 2, (40, 40, 45))
    b.add("bookcase", int(C.FURNITURE), "solid", [box((0.0, 2.3, 0.9), (1.4, 0.35, 1.8))], (120, 90, 60))
    _capsule_sofa(b, (-1.6, 1.1), -0.6, 1.8, (180, 90, 60))
    _plant(b, (1.7, 1.2))
    b.add("printer", int(C.OBJECTS), "solid", [box((2.1, -0.1, 0.2), (0.5, 0.4, 0.4), 0.9)], (210, 210, 210))
    return b


def _finish(
    name: str, builder: RoomBuilder, interior: np.ndarray, yaw: float, offset: tuple[float, float]
) -> SemanticScene:
    """Turn the local room by ``yaw`` and move it by ``offset`` (so no corner sits at the origin)."""
    transform = trimesh.transformations.rotation_matrix(yaw, [0, 0, 1])
    transform[:2, 3] = offset
    for part in builder.parts:
        part.mesh.apply_transform(transform)
    c, s = math.cos(yaw), math.sin(yaw)
    floor = interior @ np.array([[c, s], [-s, c]]) + np.asarray(offset)
    return SemanticScene(
        parts=builder.parts,
        floor_polygons=[floor],
        floor_z=0.0,
        name=name,
        metadata={"generator": "gpocc_env.scenes.foreign", "room": name},
    )


# name -> (builder, interior polygon of the room in its local frame, yaw, offset)
_ROOMS: dict[str, tuple[Callable[[], RoomBuilder], np.ndarray, float, tuple[float, float]]] = {
    "octagon_lounge": (
        octagon_lounge,
        regular_polygon((0.0, 0.0), 3.2, 8, phase=math.pi / 8),
        0.0,
        (4.0, 4.0),
    ),
    "grey_bedroom": (
        grey_bedroom,
        rotated_rectangle((0.0, 0.0), 4.4, 3.8, 0.0),
        math.radians(25),
        (3.5, 3.0),
    ),
    "hex_kitchen": (hex_kitchen, regular_polygon((0.0, 0.0), 3.0, 6), math.radians(10), (3.5, 3.5)),
    "long_gallery": (
        long_gallery,
        rotated_rectangle((0.0, 0.0), 8.5, 2.8, 0.0),
        math.radians(-15),
        (5.5, 3.0),
    ),
    "pentagon_office": (
        pentagon_office,
        regular_polygon((0.0, 0.0), 3.4, 5, phase=math.pi / 2),
        math.radians(7),
        (4.0, 4.0),
    ),
}

FOREIGN_ROOMS: tuple[str, ...] = tuple(_ROOMS)


def build_foreign_room(name: str) -> SemanticScene:
    """Build the foreign room ``name`` (one of :data:`FOREIGN_ROOMS`) from its primitives."""
    if name not in _ROOMS:
        raise ValueError(f"build_foreign_room: unknown room {name!r}; valid rooms are {list(FOREIGN_ROOMS)}")
    make, interior, yaw, offset = _ROOMS[name]
    return _finish(name, make(), interior, yaw, offset)
