"""Small objects (class objects): books, lamps, vases, bowls, boxes, laptops on tops and boards;
floor lamps, storage boxes and bins on the floor; pictures on walls. Each stands at z = 0 in its
own frame, centred on x = y = 0, so callers only translate / turn it about z.
"""

from __future__ import annotations

import numpy as np

from gpocc_env.core.classes import ClassId
from gpocc_env.scenes.procedural.furniture import plant
from gpocc_env.scenes.procedural.item import ItemObject
from gpocc_env.scenes.procedural.materials import paint, pick_color
from gpocc_env.scenes.procedural.primitives import box, box_at, cylinder, yaw_transform

_OBJ = int(ClassId.OBJECTS)


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def books(rng: np.random.Generator, max_width: float, max_height: float) -> ItemObject:
    """A row of 2-8 upright books (or a lying stack when the space is low)."""
    meshes = []
    if max_height < 0.2:
        z = 0.0
        for i in range(int(rng.integers(1, 4))):
            t = _u(rng, 0.02, 0.05)
            size = (_u(rng, 0.15, 0.24), _u(rng, 0.2, 0.3), t)
            meshes.append((f"book{i}", paint(box_at((0, 0), size, z), pick_color(rng, "bright"))))
            z += t
        return ItemObject("books", _OBJ, "solid", meshes)
    x = 0.0
    n = int(rng.integers(2, 9))
    depth = _u(rng, 0.15, 0.24)
    for i in range(n):
        t = _u(rng, 0.02, 0.05)
        h = min(_u(rng, 0.17, 0.3), max_height - 0.01)
        if x + t > max_width:
            break
        meshes.append(
            (f"book{i}", paint(box((x, -depth / 2, 0.0), (x + t, depth / 2, h)), pick_color(rng, "bright")))
        )
        x += t + 0.002
    obj = ItemObject("books", _OBJ, "solid", meshes)
    return obj.transformed(yaw_transform(0.0, (-x / 2, 0.0, 0.0)))


def table_lamp(rng: np.random.Generator, sections: int) -> ItemObject:
    """Base disc, stem, cylindrical shade."""
    base, shade = pick_color(rng, "metal"), pick_color(rng, "bedding")
    stem_h = _u(rng, 0.2, 0.35)
    r = _u(rng, 0.1, 0.16)
    meshes = [
        ("base", paint(cylinder((0, 0), r * 0.7, 0.0, 0.025, sections), base)),
        ("stem", paint(cylinder((0, 0), 0.012, 0.025, stem_h, sections), base)),
        ("shade", paint(cylinder((0, 0), r, stem_h, stem_h + _u(rng, 0.15, 0.22), sections), shade)),
    ]
    return ItemObject("lamp", _OBJ, "solid", meshes)


def floor_lamp(rng: np.random.Generator, sections: int) -> ItemObject:
    """Base disc, pole, shade: 1.4-1.7 m tall."""
    color, shade = pick_color(rng, "metal"), pick_color(rng, "bedding")
    pole = _u(rng, 1.2, 1.45)
    r = _u(rng, 0.16, 0.22)
    meshes = [
        ("base", paint(cylinder((0, 0), 0.15, 0.0, 0.03, sections), color)),
        ("pole", paint(cylinder((0, 0), 0.015, 0.03, pole, sections), color)),
        ("shade", paint(cylinder((0, 0), r, pole, pole + _u(rng, 0.2, 0.28), sections), shade)),
    ]
    return ItemObject("floor_lamp", _OBJ, "solid", meshes)


def vase(rng: np.random.Generator, sections: int, max_height: float) -> ItemObject:
    h = min(_u(rng, 0.15, 0.35), max_height - 0.01)
    r = _u(rng, 0.04, 0.09)
    mesh = paint(cylinder((0, 0), r, 0.0, h, sections), pick_color(rng, "bright"))
    return ItemObject("vase", _OBJ, "solid", [("body", mesh)])


def bowl(rng: np.random.Generator, sections: int) -> ItemObject:
    r = _u(rng, 0.08, 0.15)
    mesh = paint(cylinder((0, 0), r, 0.0, _u(rng, 0.05, 0.09), sections), pick_color(rng, "bright"))
    return ItemObject("bowl", _OBJ, "solid", [("body", mesh)])


def small_box(rng: np.random.Generator, max_height: float, big: bool = False) -> ItemObject:
    """A storage box (a bigger carton on the floor when ``big``)."""
    lo, hi = (0.3, 0.6) if big else (0.1, 0.25)
    size = (_u(rng, lo, hi), _u(rng, lo, hi), min(_u(rng, lo * 0.8, hi), max_height - 0.01))
    color = pick_color(rng, "wood" if big else "bright")
    return ItemObject("box", _OBJ, "solid", [("body", paint(box_at((0, 0), size, 0.0), color))])


def laptop(rng: np.random.Generator) -> ItemObject:
    """Closed or open laptop: a base slab and, when open, an upright lid at the back."""
    color = pick_color(rng, "metal")
    w, d = _u(rng, 0.3, 0.38), _u(rng, 0.21, 0.26)
    meshes = [("base", paint(box_at((0, 0), (w, d, 0.02), 0.0), color))]
    if rng.random() < 0.7:
        meshes.append(("lid", paint(box((-w / 2, -d / 2, 0.02), (w / 2, -d / 2 + 0.012, 0.02 + d)), color)))
    return ItemObject("laptop", _OBJ, "solid", meshes)


def bin_(rng: np.random.Generator, sections: int) -> ItemObject:
    mesh = paint(
        cylinder((0, 0), _u(rng, 0.12, 0.18), 0.0, _u(rng, 0.3, 0.45), sections), pick_color(rng, "bright")
    )
    return ItemObject("bin", _OBJ, "solid", [("body", mesh)])


def surface_object(
    rng: np.random.Generator, max_width: float, max_height: float, sections: int
) -> ItemObject | None:
    """A random small object that fits ``max_width`` (footprint) and ``max_height``; None if nothing fits."""
    choices = []
    if max_height >= 0.12:
        choices += ["books", "books", "vase", "box"]
    if max_height >= 0.45 and max_width >= 0.35:
        choices.append("lamp")
    if max_width >= 0.4 and max_height >= 0.3:
        choices.append("laptop")
    if max_width >= 0.3:
        choices.append("bowl")
    if not choices or max_width < 0.22:
        return None
    kind = choices[int(rng.integers(len(choices)))]
    if kind == "books":
        return books(rng, max_width - 0.02, max_height)
    if kind == "vase":
        return vase(rng, sections, max_height)
    if kind == "box":
        return small_box(rng, max_height)
    if kind == "lamp":
        return table_lamp(rng, sections)
    if kind == "laptop":
        return laptop(rng)
    return bowl(rng, sections)


def picture(rng: np.random.Generator) -> tuple[ItemObject, float, float]:
    """A framed picture with its back at y = 0 and bottom at z = 0; returns it, its width and height."""
    w, h = _u(rng, 0.4, 1.1), _u(rng, 0.3, 0.8)
    frame, canvas = pick_color(rng, "wood"), pick_color(rng, "bright", jitter=0.3)
    meshes = [
        ("frame", paint(box((-w / 2, 0.0, 0.0), (w / 2, 0.025, h)), frame)),
        ("canvas", paint(box((-w / 2 + 0.04, 0.025, 0.04), (w / 2 - 0.04, 0.03, h - 0.04)), canvas)),
    ]
    return ItemObject("picture", _OBJ, "solid", meshes), w, h


def floor_object(rng: np.random.Generator, sections: int) -> ItemObject:
    """A floor-standing small object: plant, floor lamp, carton or bin."""
    kind = int(rng.integers(4))
    if kind == 0:
        return plant(rng, sections)
    if kind == 1:
        return floor_lamp(rng, sections)
    if kind == 2:
        return small_box(rng, 0.7, big=True)
    return bin_(rng, sections)


def footprint_of(obj: ItemObject) -> tuple[float, float, float]:
    """``(width, depth, height)`` of an object's axis-aligned bounds in its own frame."""
    lo = np.min([m.bounds[0] for _, m in obj.meshes], axis=0)
    hi = np.max([m.bounds[1] for _, m in obj.meshes], axis=0)
    size = hi - lo
    return float(size[0]), float(size[1]), float(hi[2])
