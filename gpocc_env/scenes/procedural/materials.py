"""Colours and small procedural textures for generated scenes.

Each object instance gets its own colour: a palette entry jittered per instance, so a learned model
cannot tell classes apart by colour alone. Some floors and walls carry a small texture (wood planks,
floor tiles, wallpaper stripes) as a trimesh ``TextureVisuals`` whose UVs are in metres divided by
the texture's tile size (glTF's default sampler repeats the tile).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from PIL import Image

from gpocc_env.scenes.procedural.primitives import Geom, Texture

Palette = Literal[
    "wood", "fabric", "metal", "paint", "ceiling", "bedding", "screen", "bright", "plant", "glass"
]

_PALETTES: dict[str, np.ndarray] = {
    "wood": np.array(
        [
            [150, 111, 51],
            [193, 154, 107],
            [120, 81, 45],
            [222, 184, 135],
            [101, 67, 33],
            [235, 228, 212],
            [60, 45, 35],
        ],
        dtype=np.float64,
    ),
    "fabric": np.array(
        [
            [80, 90, 120],
            [140, 60, 60],
            [90, 120, 90],
            [180, 170, 150],
            [60, 60, 60],
            [200, 190, 170],
            [120, 100, 140],
            [40, 70, 110],
            [170, 120, 70],
        ],
        dtype=np.float64,
    ),
    "metal": np.array(
        [[60, 60, 60], [180, 180, 185], [30, 30, 30], [200, 200, 200], [140, 120, 90]], dtype=np.float64
    ),
    "paint": np.array(
        [
            [235, 232, 225],
            [220, 225, 230],
            [240, 230, 210],
            [205, 215, 200],
            [230, 215, 215],
            [250, 250, 250],
            [200, 210, 225],
        ],
        dtype=np.float64,
    ),
    "ceiling": np.array([[245, 245, 242], [235, 235, 235], [250, 248, 240]], dtype=np.float64),
    "bedding": np.array(
        [[245, 245, 245], [210, 225, 240], [240, 220, 220], [200, 200, 190], [150, 170, 200]],
        dtype=np.float64,
    ),
    "screen": np.array([[18, 18, 22], [25, 25, 30], [10, 12, 20]], dtype=np.float64),
    "bright": np.array(
        [
            [200, 40, 40],
            [40, 90, 180],
            [230, 180, 40],
            [50, 150, 80],
            [230, 120, 40],
            [120, 60, 150],
            [220, 220, 220],
            [30, 30, 30],
        ],
        dtype=np.float64,
    ),
    "plant": np.array([[50, 120, 50], [70, 140, 60], [40, 100, 60]], dtype=np.float64),
    "glass": np.array([[170, 200, 220], [150, 185, 210]], dtype=np.float64),
}


def pick_color(rng: np.random.Generator, palette: Palette, jitter: float = 0.12) -> np.ndarray:
    """A ``[4]`` uint8 RGBA colour: a random palette entry, scaled and shifted per channel by ``jitter``."""
    table = _PALETTES[palette]
    base = table[int(rng.integers(len(table)))]
    scale = 1.0 + rng.uniform(-jitter, jitter, size=3)
    shift = rng.uniform(-12.0, 12.0, size=3) * (jitter > 0)
    rgb = np.clip(np.rint(base * scale + shift), 0, 255).astype(np.uint8)
    return np.concatenate([rgb, np.array([255], dtype=np.uint8)])


def paint(geom: Geom, rgba: np.ndarray) -> Geom:
    """``geom`` with every vertex coloured ``rgba`` (``[4]`` uint8)."""
    return Geom(geom.vertices, geom.faces, np.asarray(rgba, dtype=np.uint8).copy(), None)


def wood_texture(rng: np.random.Generator, size: int) -> Image.Image:
    """A ``size`` x ``size`` RGB tile of five wood planks (the tile spans 1 m: planks are 0.2 m wide)."""
    base = pick_color(rng, "wood", jitter=0.08)[:3].astype(np.float64)
    img = np.empty((size, size, 3), dtype=np.float64)
    plank = np.minimum(np.arange(size) * 5 // size, 4)
    plank_tone = rng.uniform(0.85, 1.1, size=5)
    grain = rng.uniform(0.93, 1.07, size=(size, 1))  # along-plank streaks
    img[:] = base[None, None, :] * plank_tone[plank][None, :, None] * grain[:, :, None]
    seams = (np.arange(size) * 5 % size) < 5
    img[:, seams] *= 0.6  # dark gaps between planks
    return Image.fromarray(np.clip(np.rint(img), 0, 255).astype(np.uint8))


def tile_texture(rng: np.random.Generator, size: int) -> Image.Image:
    """A ``size`` x ``size`` RGB tile of 2 x 2 floor tiles with grout lines (the tile spans 1 m)."""
    a = pick_color(rng, "paint", jitter=0.1)[:3].astype(np.float64)
    b = a * rng.uniform(0.75, 0.95)
    ij = np.arange(size) * 2 // size
    checker = (ij[:, None] + ij[None, :]) % 2
    img = np.where(checker[..., None] == 0, a, b)
    grout = (np.arange(size) % (size // 2)) < max(1, size // 32)
    img[grout, :] = 90.0
    img[:, grout] = 90.0
    return Image.fromarray(np.clip(np.rint(img), 0, 255).astype(np.uint8))


def stripe_texture(rng: np.random.Generator, size: int) -> Image.Image:
    """A ``size`` x ``size`` RGB wallpaper tile of vertical stripes (the tile spans 1 m)."""
    a = pick_color(rng, "paint", jitter=0.1)[:3].astype(np.float64)
    b = pick_color(rng, "fabric", jitter=0.1)[:3].astype(np.float64) * 0.3 + a * 0.7
    count = int(rng.integers(3, 8))
    stripe = (np.arange(size) * count * 2 // size) % 2
    img = np.where(stripe[None, :, None] == 0, a[None, None, :], b[None, None, :]) * np.ones((size, 1, 1))
    return Image.fromarray(np.clip(np.rint(img), 0, 255).astype(np.uint8))


def apply_planar_texture(
    geom: Geom, image: Image.Image, u_axis: np.ndarray, v_axis: np.ndarray, tile_m: float = 1.0
) -> Geom:
    """``geom`` textured by projecting its vertices onto two world axes.

    Args:
        geom: The shape to texture.
        image: The texture tile.
        u_axis: ``[3]`` world direction of the texture's u coordinate.
        v_axis: ``[3]`` world direction of the texture's v coordinate.
        tile_m: Metres covered by one repetition of the tile.
    """
    uv = np.stack(
        [geom.vertices @ np.asarray(u_axis, float), geom.vertices @ np.asarray(v_axis, float)], axis=1
    )
    return Geom(geom.vertices, geom.faces, None, Texture(image, uv / tile_m))
