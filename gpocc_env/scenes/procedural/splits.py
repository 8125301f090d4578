"""Seeded scene generation and the named train / val / test splits (disjoint seed ranges).

``generate_scene(seed)`` draws everything from one ``np.random.default_rng(seed)`` in a fixed order,
so the same seed gives the same scene, byte for byte once saved (:func:`gpocc_env.scenes.save_scene`).
"""

from __future__ import annotations

import json
from dataclasses import asdict

import numpy as np

from gpocc_env.scenes.procedural.builder import SceneBuilder
from gpocc_env.scenes.procedural.config import GeneratorConfig
from gpocc_env.scenes.procedural.furnish import furnish_room
from gpocc_env.scenes.procedural.layout import Layout, door_gap_rect, sample_layout
from gpocc_env.scenes.procedural.shell import build_shell
from gpocc_env.scenes.scene import SemanticScene

GENERATOR_VERSION = 1

SPLITS: dict[str, range] = {
    "train": range(0, 100_000),
    "val": range(100_000, 110_000),
    "test": range(110_000, 120_000),
}


def _scene_name(seed: int) -> str:
    for split, seeds in SPLITS.items():
        if seed in seeds:
            return f"proc-{split}-{seed - seeds.start:05d}"
    return f"proc-seed-{seed}"


def _floor_polygons(layout: Layout, thickness: float) -> list[np.ndarray]:
    """Room interiors (inside the walls) plus each door gap, as counter-clockwise ``[4, 2]`` xy."""
    polygons = [room.rect.shrunk(thickness / 2).polygon() for room in layout.rooms]
    polygons += [door_gap_rect(wall, opening, thickness).polygon() for wall, opening in layout.doors()]
    return polygons


def _layout_metadata(layout: Layout) -> dict:
    return {
        "height": layout.height,
        "rooms": [
            {"index": r.index, "type": r.room_type, "rect": [r.rect.x0, r.rect.y0, r.rect.x1, r.rect.y1]}
            for r in layout.rooms
        ],
        "doors": [
            {"axis": w.axis, "coord": w.coord, "u0": o.u0, "u1": o.u1, "height": o.z1}
            for w, o in layout.doors()
        ],
        "windows": [
            {"axis": w.axis, "coord": w.coord, "u0": o.u0, "u1": o.u1, "z0": o.z0, "z1": o.z1}
            for w, o in layout.windows()
        ],
    }


def generate_scene(seed: int, config: GeneratorConfig | None = None) -> SemanticScene:
    """Generate a furnished indoor scene of 1-4 rooms from ``seed`` (world frame, z up, metres).

    Args:
        seed: Non-negative integer; the split a seed belongs to is in :data:`SPLITS`.
        config: Generator knobs; ``GeneratorConfig()`` when omitted.

    Returns:
        A :class:`SemanticScene` with floor at z = 0, its navigable floor polygons, and
        ``metadata`` holding the seed, generator version and the room / door / window layout.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"generate_scene: seed must be a non-negative int, got {seed!r}")
    seed = int(seed)
    config = GeneratorConfig() if config is None else config
    rng = np.random.default_rng(seed)
    layout = sample_layout(rng, config)
    builder = SceneBuilder()
    build_shell(rng, layout, config, builder)
    for room in layout.rooms:
        objects, _ = furnish_room(rng, room, layout, config)
        for obj in objects:
            builder.add(f"room{room.index}/{obj.name}", obj.class_id, obj.kind, obj.meshes)
    metadata = {
        "generator": "gpocc_env.scenes.procedural",
        "generator_version": GENERATOR_VERSION,
        "seed": seed,
        "config": json.loads(json.dumps(asdict(config))),  # JSON-native: survives save / load
        **_layout_metadata(layout),
    }
    return SemanticScene(
        parts=builder.parts,
        floor_polygons=_floor_polygons(layout, config.wall_thickness),
        floor_z=0.0,
        name=_scene_name(seed),
        metadata=metadata,
    )


def scene_for_split(split: str, index: int, config: GeneratorConfig | None = None) -> SemanticScene:
    """The ``index``-th scene of a named split (``"train"``, ``"val"``, ``"test"``)."""
    if split not in SPLITS:
        raise ValueError(f"scene_for_split: unknown split {split!r}; valid splits are {sorted(SPLITS)}")
    seeds = SPLITS[split]
    if not 0 <= index < len(seeds):
        raise ValueError(
            f"scene_for_split: index {index} out of range for split {split!r} (0..{len(seeds) - 1})"
        )
    return generate_scene(seeds[index], config)
