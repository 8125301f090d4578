"""Composite furniture builders (local item frame, see :mod:`item`): tables, chairs, beds, sofas,
storage furniture and TVs, each made of closed boxes / cylinders with plausible sizes (metres).

Sizes follow common catalogue dimensions: dining tables 0.72-0.76 m high, seats 0.42-0.48 m,
beds 2.0 m long, wardrobes 1.9-2.2 m tall, TVs with a 16:9 screen.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from gpocc_env.core.classes import ClassId
from gpocc_env.scenes.procedural.item import Item, ItemObject, Surface
from gpocc_env.scenes.procedural.materials import paint, pick_color
from gpocc_env.scenes.procedural.primitives import box, box_at, cylinder, sphere, yaw_transform

TableStyle = Literal["dining", "coffee", "desk", "round"]
StorageStyle = Literal["wardrobe", "dresser", "nightstand", "cabinet", "tv_stand"]


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _legs(w: float, d: float, h: float, leg: float, inset: float, color: np.ndarray) -> list:
    """Four square legs under a ``w`` x ``d`` top, from the floor to height ``h``."""
    out = []
    for i, (sx, sy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1))):
        cx = sx * (w / 2 - inset - leg / 2)
        cy = sy * (d / 2 - inset - leg / 2)
        out.append((f"leg{i}", paint(box_at((cx, cy), (leg, leg, h), 0.0), color)))
    return out


def table(rng: np.random.Generator, style: TableStyle, sections: int = 12) -> Item:
    """A table: ``dining``, ``coffee``, ``desk`` or ``round`` (top + legs or pedestal), class table."""
    wood = pick_color(rng, "wood")
    legs_color = wood if rng.random() < 0.6 else pick_color(rng, "metal")
    if style == "round":
        r, h, top = _u(rng, 0.4, 0.6), _u(rng, 0.72, 0.76), _u(rng, 0.03, 0.045)
        meshes = [
            ("top", paint(cylinder((0, 0), r, h - top, h, sections), wood)),
            ("pedestal", paint(cylinder((0, 0), 0.05, 0.03, h - top, sections), legs_color)),
            ("foot", paint(cylinder((0, 0), r * 0.55, 0.0, 0.03, sections), legs_color)),
        ]
        s = r / math.sqrt(2)
        obj = ItemObject("table", int(ClassId.TABLE), "solid", meshes)
        return Item("round_table", 2 * r, 2 * r, h, [obj], [Surface(-s, -s, s, s, h)])
    dims = {
        "dining": ((1.1, 1.8), (0.75, 1.0), (0.72, 0.76)),
        "coffee": ((0.8, 1.3), (0.45, 0.7), (0.38, 0.48)),
        "desk": ((1.0, 1.6), (0.55, 0.75), (0.72, 0.76)),
    }[style]
    w, d, h = (_u(rng, *r) for r in dims)
    top = _u(rng, 0.03, 0.05)
    meshes = [("top", paint(box_at((0, 0), (w, d, top), h - top), wood))]
    leg = _u(rng, 0.04, 0.07)
    if style == "desk" and rng.random() < 0.4:  # panel-sided desk
        for i, sx in enumerate((-1, 1)):
            panel = box_at((sx * (w / 2 - 0.015), 0), (0.03, d * 0.95, h - top), 0.0)
            meshes.append((f"side{i}", paint(panel, legs_color)))
    else:
        meshes += _legs(w, d, h - top, leg, 0.04, legs_color)
    m = 0.06
    obj = ItemObject("table", int(ClassId.TABLE), "solid", meshes)
    return Item(f"{style}_table", w, d, h, [obj], [Surface(-w / 2 + m, -d / 2 + m, w / 2 - m, d / 2 - m, h)])


def chair(rng: np.random.Generator, color: np.ndarray | None = None, stool: bool = False) -> Item:
    """A chair (seat + back + four legs) or a stool (seat + legs); front towards +y, class chair."""
    color = pick_color(rng, "wood" if rng.random() < 0.5 else "fabric") if color is None else color
    legs_color = color if rng.random() < 0.5 else pick_color(rng, "metal")
    w, d, seat_h, seat_t = _u(rng, 0.4, 0.48), _u(rng, 0.4, 0.48), _u(rng, 0.43, 0.48), _u(rng, 0.04, 0.06)
    if stool:
        seat_h = _u(rng, 0.45, 0.7)
    meshes = [("seat", paint(box_at((0, 0), (w, d, seat_t), seat_h - seat_t), color))]
    meshes += _legs(w, d, seat_h - seat_t, _u(rng, 0.03, 0.045), 0.01, legs_color)
    height = seat_h
    if not stool:
        back_h, back_t = _u(rng, 0.35, 0.5), _u(rng, 0.03, 0.05)
        back = box((-w / 2, -d / 2, seat_h), (w / 2, -d / 2 + back_t, seat_h + back_h))
        meshes.append(("back", paint(back, color)))
        height = seat_h + back_h
    obj = ItemObject("stool" if stool else "chair", int(ClassId.CHAIR), "solid", meshes)
    return Item(obj.name, w, d, height, [obj])


def armchair(rng: np.random.Generator) -> Item:
    """An upholstered armchair (base, back, two arms), class chair as in NYU40's ``chair``."""
    color = pick_color(rng, "fabric")
    w, d, seat_h = _u(rng, 0.7, 0.9), _u(rng, 0.7, 0.85), _u(rng, 0.4, 0.45)
    arm, back_t, back_h = _u(rng, 0.1, 0.16), _u(rng, 0.12, 0.2), _u(rng, 0.75, 0.9)
    meshes = [
        ("base", paint(box((-w / 2, -d / 2, 0.0), (w / 2, d / 2, seat_h)), color)),
        ("back", paint(box((-w / 2, -d / 2, seat_h), (w / 2, -d / 2 + back_t, back_h)), color)),
        (
            "arm_left",
            paint(box((-w / 2, -d / 2 + back_t, seat_h), (-w / 2 + arm, d / 2, seat_h + 0.2)), color),
        ),
        (
            "arm_right",
            paint(box((w / 2 - arm, -d / 2 + back_t, seat_h), (w / 2, d / 2, seat_h + 0.2)), color),
        ),
    ]
    return Item("armchair", w, d, back_h, [ItemObject("armchair", int(ClassId.CHAIR), "solid", meshes)])


def sofa(rng: np.random.Generator) -> Item:
    """A sofa: base, seat cushions, back, two arms; class sofa."""
    color = pick_color(rng, "fabric")
    cushion_color = pick_color(rng, "fabric") if rng.random() < 0.3 else color
    w, d = _u(rng, 1.5, 2.4), _u(rng, 0.82, 0.98)
    base_h, seat_h, back_h = _u(rng, 0.25, 0.32), _u(rng, 0.42, 0.46), _u(rng, 0.78, 0.92)
    arm, back_t = _u(rng, 0.14, 0.22), _u(rng, 0.16, 0.24)
    arm_h = _u(rng, 0.58, 0.68)
    meshes = [
        ("base", paint(box((-w / 2, -d / 2, 0.0), (w / 2, d / 2, base_h)), color)),
        ("back", paint(box((-w / 2, -d / 2, base_h), (w / 2, -d / 2 + back_t, back_h)), color)),
        ("arm_left", paint(box((-w / 2, -d / 2 + back_t, base_h), (-w / 2 + arm, d / 2, arm_h)), color)),
        ("arm_right", paint(box((w / 2 - arm, -d / 2 + back_t, base_h), (w / 2, d / 2, arm_h)), color)),
    ]
    n = 2 if w < 1.9 else 3
    inner = w - 2 * arm
    for i in range(n):
        x0 = -w / 2 + arm + i * inner / n
        cushion = box((x0 + 0.005, -d / 2 + back_t, base_h), (x0 + inner / n - 0.005, d / 2 - 0.02, seat_h))
        meshes.append((f"cushion{i}", paint(cushion, cushion_color)))
    return Item("sofa", w, d, back_h, [ItemObject("sofa", int(ClassId.SOFA), "solid", meshes)])


def bed(rng: np.random.Generator) -> Item:
    """A bed: frame, mattress, headboard at the back (-y), blanket; pillows as separate objects."""
    frame_color, bedding = pick_color(rng, "wood"), pick_color(rng, "bedding")
    double = rng.random() < 0.6
    w = _u(rng, 1.4, 1.8) if double else _u(rng, 0.9, 1.05)
    d = _u(rng, 2.0, 2.15)
    frame_h, mattress_t = _u(rng, 0.22, 0.35), _u(rng, 0.18, 0.26)
    head_h, head_t = _u(rng, 0.85, 1.2), _u(rng, 0.05, 0.09)
    top = frame_h + mattress_t
    meshes = [
        ("frame", paint(box((-w / 2, -d / 2 + head_t, 0.0), (w / 2, d / 2, frame_h)), frame_color)),
        (
            "mattress",
            paint(box((-w / 2 + 0.02, -d / 2 + head_t, frame_h), (w / 2 - 0.02, d / 2 - 0.02, top)), bedding),
        ),
        ("headboard", paint(box((-w / 2, -d / 2, 0.0), (w / 2, -d / 2 + head_t, head_h)), frame_color)),
        (
            "blanket",
            paint(
                box((-w / 2 + 0.01, -d / 2 + 0.6, top), (w / 2 - 0.01, d / 2 - 0.01, top + 0.04)),
                pick_color(rng, "fabric"),
            ),
        ),
    ]
    objects = [ItemObject("bed", int(ClassId.BED), "solid", meshes)]
    pillow_color = pick_color(rng, "bedding")
    for i in range(2 if double else 1):
        px = (i - 0.5) * w / 2 if double else 0.0
        pillow = box_at((px, -d / 2 + head_t + 0.22), (min(0.6, w / 2 - 0.05), 0.38, 0.12), top)
        objects.append(
            ItemObject("pillow", int(ClassId.OBJECTS), "solid", [("pillow", paint(pillow, pillow_color))])
        )
    return Item("bed", w, d, head_h, objects)


def storage(rng: np.random.Generator, style: StorageStyle) -> Item:
    """Storage furniture, class furniture: ``wardrobe``, ``dresser``, ``nightstand``, ``cabinet``
    (a sideboard) or ``tv_stand``: a carcass box, door / drawer fronts and knobs."""
    dims = {
        "wardrobe": ((0.8, 1.6), (0.55, 0.62), (1.9, 2.2)),
        "dresser": ((0.8, 1.4), (0.42, 0.52), (0.75, 0.95)),
        "nightstand": ((0.4, 0.55), (0.35, 0.45), (0.45, 0.6)),
        "cabinet": ((0.9, 1.8), (0.4, 0.5), (0.7, 0.9)),
        "tv_stand": ((1.2, 1.8), (0.35, 0.45), (0.4, 0.55)),
    }[style]
    w, d, h = (_u(rng, *r) for r in dims)
    color = pick_color(rng, "wood")
    front_color = color if rng.random() < 0.5 else pick_color(rng, "paint")
    knob_color = pick_color(rng, "metal")
    meshes = [("body", paint(box((-w / 2, -d / 2, 0.0), (w / 2, d / 2 - 0.02, h)), color))]
    if style in ("wardrobe", "cabinet", "tv_stand"):
        n = max(1, round(w / 0.5))
        fronts = [(-w / 2 + i * w / n, -w / 2 + (i + 1) * w / n, 0.08, h - 0.03) for i in range(n)]
    else:  # drawers stacked
        n = max(2, round(h / 0.22))
        fronts = [
            (-w / 2, w / 2, 0.05 + i * (h - 0.08) / n, 0.05 + (i + 1) * (h - 0.08) / n) for i in range(n)
        ]
    for i, (x0, x1, z0, z1) in enumerate(fronts):
        front = box((x0 + 0.006, d / 2 - 0.02, z0 + 0.006), (x1 - 0.006, d / 2, z1 - 0.006))
        meshes.append((f"front{i}", paint(front, front_color)))
        kx = (
            (x0 + x1) / 2
            if style not in ("wardrobe", "cabinet", "tv_stand")
            else (x1 - 0.06 if i % 2 else x0 + 0.06)
        )
        kz = (z0 + z1) / 2
        meshes.append(
            (
                f"knob{i}",
                paint(box((kx - 0.03, d / 2, kz - 0.012), (kx + 0.03, d / 2 + 0.02, kz + 0.012)), knob_color),
            )
        )
    obj = ItemObject(style, int(ClassId.FURNITURE), "solid", meshes)
    m = 0.04
    return Item(style, w, d, h, [obj], [Surface(-w / 2 + m, -d / 2 + m, w / 2 - m, d / 2 - m, h, 0.6)])


def bookshelf(rng: np.random.Generator) -> Item:
    """An open bookshelf: two sides, back, top, bottom and boards; class furniture. Its boards are
    surfaces (with the clearance to the next board) for books and small objects."""
    w, d, h = _u(rng, 0.6, 1.2), _u(rng, 0.28, 0.36), _u(rng, 1.1, 2.0)
    color = pick_color(rng, "wood")
    t = 0.02
    n_boards = max(2, round(h / 0.38))
    meshes = [
        ("side_left", paint(box((-w / 2, -d / 2, 0.0), (-w / 2 + t, d / 2, h)), color)),
        ("side_right", paint(box((w / 2 - t, -d / 2, 0.0), (w / 2, d / 2, h)), color)),
        ("back", paint(box((-w / 2 + t, -d / 2, 0.0), (w / 2 - t, -d / 2 + t, h)), color)),
        ("top", paint(box((-w / 2 + t, -d / 2 + t, h - t), (w / 2 - t, d / 2, h)), color)),
    ]
    surfaces = []
    gap = (h - t) / n_boards
    for i in range(n_boards):
        z = i * gap
        meshes.append(
            (f"board{i}", paint(box((-w / 2 + t, -d / 2 + t, z), (w / 2 - t, d / 2, z + t)), color))
        )
        surfaces.append(
            Surface(
                -w / 2 + t + 0.01, -d / 2 + t + 0.01, w / 2 - t - 0.01, d / 2 - 0.02, z + t, gap - t - 0.02
            )
        )
    surfaces.append(Surface(-w / 2 + 0.03, -d / 2 + 0.03, w / 2 - 0.03, d / 2 - 0.03, h, 0.4))
    return Item(
        "bookshelf", w, d, h, [ItemObject("bookshelf", int(ClassId.FURNITURE), "solid", meshes)], surfaces
    )


def tv(rng: np.random.Generator, wall_mounted: bool) -> ItemObject:
    """A TV (screen + bezel, plus a foot when it stands), class tvs, centred at x = 0.

    A standing TV has its foot's bottom at z = 0 (put it on a stand top); a wall-mounted one has its
    screen's bottom at z = 0 and its back at y = 0 (the wall) so the caller lifts it to the mount height.
    """
    w = _u(rng, 0.8, 1.45)
    h, t = w * 9 / 16 + 0.04, _u(rng, 0.04, 0.07)
    bezel, screen = pick_color(rng, "screen", jitter=0.05), pick_color(rng, "screen", jitter=0.02)
    y0 = 0.0 if wall_mounted else -t / 2
    z0 = 0.0 if wall_mounted else 0.08
    meshes = [
        ("body", paint(box((-w / 2, y0, z0), (w / 2, y0 + t, z0 + h)), bezel)),
        (
            "screen",
            paint(
                box((-w / 2 + 0.02, y0 + t, z0 + 0.02), (w / 2 - 0.02, y0 + t + 0.005, z0 + h - 0.02)), screen
            ),
        ),
    ]
    if not wall_mounted:
        meshes.append(("neck", paint(box_at((0, 0), (0.06, 0.04, 0.08), 0.0), bezel)))
        meshes.append(("foot", paint(box_at((0, 0), (0.35, 0.2, 0.015), 0.0), bezel)))
    return ItemObject("tv", int(ClassId.TVS), "solid", meshes)


def monitor(rng: np.random.Generator) -> ItemObject:
    """A desk monitor (screen, neck, foot) standing at z = 0, class tvs."""
    w = _u(rng, 0.5, 0.7)
    h = w * 9 / 16
    color = pick_color(rng, "screen", jitter=0.05)
    meshes = [
        ("screen", paint(box((-w / 2, -0.02, 0.12), (w / 2, 0.02, 0.12 + h)), color)),
        ("neck", paint(box_at((0, -0.04), (0.05, 0.03, 0.14), 0.0), color)),
        ("foot", paint(box_at((0, -0.02), (0.22, 0.16, 0.012), 0.0), color)),
    ]
    return ItemObject("monitor", int(ClassId.TVS), "solid", meshes)


def tv_on_stand(rng: np.random.Generator) -> Item:
    """A TV stand (furniture) with a TV on top (tvs); the TV's spot is not offered as a surface."""
    stand = storage(rng, "tv_stand")
    screen = tv(rng, wall_mounted=False)
    on_top = screen.transformed(yaw_transform(0.0, (0.0, 0.0, stand.height)))
    tv_height = max(m.bounds[1, 2] for _, m in on_top.meshes)
    s = stand.surfaces[0]
    side = [Surface(s.x0, s.y0, s.x0 + 0.25, s.y1, s.z), Surface(s.x1 - 0.25, s.y0, s.x1, s.y1, s.z)]
    return Item("tv_stand", stand.width, stand.depth, tv_height, [*stand.objects, on_top], side)


def plant(rng: np.random.Generator, sections: int = 12) -> ItemObject:
    """A potted plant (pot cylinder + foliage sphere), class objects; stands at z = 0."""
    r, h = _u(rng, 0.12, 0.2), _u(rng, 0.25, 0.4)
    leaves = _u(rng, 0.22, 0.38)
    meshes = [
        ("pot", paint(cylinder((0, 0), r, 0.0, h, sections), pick_color(rng, "bright"))),
        ("foliage", paint(sphere((0.0, 0.0, h + leaves * 0.8), leaves, 1.1), pick_color(rng, "plant"))),
    ]
    return ItemObject("plant", int(ClassId.OBJECTS), "solid", meshes)
