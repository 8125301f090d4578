"""The building shell of a generated scene: walls with openings, floor and ceiling slabs, windows.

All of it is ``shell`` geometry (voxelized as surfaces). The floor slab's top is at z = 0 and the
ceiling slab's bottom at the layout height (task brief); walls are boxes of the configured thickness
centred on the layout's wall lines, cut around door and window openings.
"""

from __future__ import annotations

import numpy as np

from gpocc_env.core.classes import ClassId
from gpocc_env.scenes.procedural.builder import SceneBuilder
from gpocc_env.scenes.procedural.config import GeneratorConfig
from gpocc_env.scenes.procedural.layout import Layout, Opening, Wall
from gpocc_env.scenes.procedural.materials import (
    apply_planar_texture,
    paint,
    pick_color,
    stripe_texture,
    tile_texture,
    wood_texture,
)
from gpocc_env.scenes.procedural.primitives import Geom, box

_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])
_Z = np.array([0.0, 0.0, 1.0])


def _wall_box(wall: Wall, u0: float, u1: float, z0: float, z1: float, half: float) -> Geom:
    """Box covering ``[u0, u1]`` along ``wall`` and ``[z0, z1]`` in height, ``2 * half`` thick."""
    c = wall.coord
    if wall.axis == 0:
        return box((u0, c - half, z0), (u1, c + half, z1))
    return box((c - half, u0, z0), (c + half, u1, z1))


def wall_pieces(wall: Wall, height: float, thickness: float) -> list[Geom]:
    """Boxes of one wall: full-height pieces between openings, plus lintels and sills around them.

    Outside walls are lengthened by half a thickness at each end so the corners close.
    """
    half = thickness / 2
    start, end = (wall.start - half, wall.end + half) if wall.outside else (wall.start, wall.end)
    pieces: list[Geom] = []
    cursor = start
    for opening in wall.openings:
        if opening.u0 > cursor + 1e-6:
            pieces.append(_wall_box(wall, cursor, opening.u0, 0.0, height, half))
        if opening.z0 > 1e-6:
            pieces.append(_wall_box(wall, opening.u0, opening.u1, 0.0, opening.z0, half))
        if opening.z1 < height - 1e-6:
            pieces.append(_wall_box(wall, opening.u0, opening.u1, opening.z1, height, half))
        cursor = opening.u1
    if end > cursor + 1e-6:
        pieces.append(_wall_box(wall, cursor, end, 0.0, height, half))
    return pieces


def _window_meshes(
    rng: np.random.Generator, wall: Wall, opening: Opening, thickness: float
) -> list[tuple[str, Geom]]:
    """A glass pane in the opening and a frame around it (with a mullion on wide windows)."""
    frame_color = pick_color(rng, "paint" if rng.random() < 0.7 else "wood", jitter=0.05)
    glass_color = pick_color(rng, "glass", jitter=0.05)
    bar = 0.05
    frame_half = min(0.04, thickness / 2)
    u0, u1, z0, z1 = opening.u0, opening.u1, opening.z0, opening.z1
    meshes = [("pane", paint(_wall_box(wall, u0 + bar, u1 - bar, z0 + bar, z1 - bar, 0.01), glass_color))]
    bars = [
        ("frame_bottom", (u0, u1, z0, z0 + bar)),
        ("frame_top", (u0, u1, z1 - bar, z1)),
        ("frame_left", (u0, u0 + bar, z0 + bar, z1 - bar)),
        ("frame_right", (u1 - bar, u1, z0 + bar, z1 - bar)),
    ]
    if u1 - u0 > 1.2:
        mid = (u0 + u1) / 2
        bars.append(("mullion", (mid - bar / 2, mid + bar / 2, z0 + bar, z1 - bar)))
    for name, (a, b, c, d) in bars:
        meshes.append((name, paint(_wall_box(wall, a, b, c, d, frame_half), frame_color)))
    return meshes


def _curtain_meshes(
    rng: np.random.Generator, wall: Wall, opening: Opening, inward: float, thickness: float, height: float
) -> list[tuple[str, Geom]]:
    """Two curtain panels beside a window, hanging a few centimetres into the room."""
    color = pick_color(rng, "fabric")
    panel = float(rng.uniform(0.25, 0.4))
    top = min(opening.z1 + 0.15, height - 0.02)
    off = inward * (thickness / 2 + 0.06)
    shifted = Wall(wall.axis, wall.coord + off, wall.start, wall.end, wall.outside)
    bottom = 0.02 if rng.random() < 0.5 else max(opening.z0 - 0.1, 0.02)
    return [
        ("left", paint(_wall_box(shifted, opening.u0 - panel, opening.u0 + 0.05, bottom, top, 0.02), color)),
        ("right", paint(_wall_box(shifted, opening.u1 - 0.05, opening.u1 + panel, bottom, top, 0.02), color)),
    ]


def _inward_sign(wall: Wall, layout: Layout) -> float:
    """+1 if the room side of an outside wall is towards larger coordinates, else -1."""
    fp = layout.footprint
    low = fp.y0 if wall.axis == 0 else fp.x0
    return 1.0 if abs(wall.coord - low) < 1e-9 else -1.0


def build_shell(
    rng: np.random.Generator, layout: Layout, config: GeneratorConfig, builder: SceneBuilder
) -> None:
    """Add floors, ceilings, walls and windows of ``layout`` to ``builder`` (world frame)."""
    t, slab, h = config.wall_thickness, config.slab_thickness, layout.height
    for room in layout.rooms:
        r = room.rect
        floor = box((r.x0, r.y0, -slab), (r.x1, r.y1, 0.0))
        if rng.random() < config.textured_floor_probability:
            texture = wood_texture if rng.random() < 0.6 else tile_texture
            floor = apply_planar_texture(floor, texture(rng, config.texture_size), _X, _Y)
        else:
            floor = paint(floor, pick_color(rng, "wood" if rng.random() < 0.5 else "paint"))
        builder.add(f"room{room.index}/floor", int(ClassId.FLOOR), "shell", [("slab", floor)])
        ceiling = paint(box((r.x0, r.y0, h), (r.x1, r.y1, h + slab)), pick_color(rng, "ceiling", jitter=0.03))
        builder.add(f"room{room.index}/ceiling", int(ClassId.CEILING), "shell", [("slab", ceiling)])
    for k, wall in enumerate(layout.walls):
        pieces = wall_pieces(wall, h, t)
        if rng.random() < config.textured_wall_probability:
            image = stripe_texture(rng, config.texture_size)
            along = _X if wall.axis == 0 else _Y
            pieces = [apply_planar_texture(piece, image, along, _Z) for piece in pieces]
        else:
            color = pick_color(rng, "paint", jitter=0.05)
            pieces = [paint(piece, color) for piece in pieces]
        builder.add(
            f"wall{k:02d}", int(ClassId.WALL), "shell", [(f"piece{i}", p) for i, p in enumerate(pieces)]
        )
        for j, opening in enumerate(wall.openings):
            if opening.kind != "window":
                continue
            builder.add(
                f"wall{k:02d}/window{j}", int(ClassId.WINDOW), "shell", _window_meshes(rng, wall, opening, t)
            )
            if wall.outside and rng.random() < 0.4:
                meshes = _curtain_meshes(rng, wall, opening, _inward_sign(wall, layout), t, h)
                builder.add(f"wall{k:02d}/curtain{j}", int(ClassId.WINDOW), "shell", meshes)
