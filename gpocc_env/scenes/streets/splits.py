"""Seeded street scenes and their train / val / test splits (the seed ranges of the indoor generator).

``generate_streets(seed)`` draws everything from one ``np.random.default_rng(seed)`` in a fixed order,
so that a seed always gives the same streets, static scene and traffic.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass

import numpy as np

from gpocc_env.scenes.procedural.primitives import Geom
from gpocc_env.scenes.procedural.splits import SPLITS
from gpocc_env.scenes.scene import PartKind, SemanticScene
from gpocc_env.scenes.streets.actors import MOVING_VEHICLES, SPEED_M_S, MovingActor, Traffic
from gpocc_env.scenes.streets.build import (
    Obstacle,
    StreetBuilder,
    build_block,
    build_roads,
    build_roadside,
    land_cells,
)
from gpocc_env.scenes.streets.config import StreetConfig
from gpocc_env.scenes.streets.network import Polyline, RoadNetwork

STREETS_VERSION = 1
TRAFFIC_ROUTE_SEGMENTS = 40  # long enough for any episode: 40 segments of >= 40 m at <= 9 m/s is > 170 s


@dataclass(eq=False)
class StreetScene:
    """A generated street scene: the static scene, its road network, obstacles and moving traffic.

    Attributes:
        scene: The static geometry (:class:`SemanticScene` of outdoor-class parts, one per class);
            ``floor_polygons`` are the carriageways.
        network: The road grid (lanes, routes).
        shapes: ``(class id, kind, geom)`` of every static shape, for the voxeliser.
        obstacles: Footprints of the static solids a vehicle could drive into.
        traffic: The vehicles and pedestrians that move (not in ``scene``).
        seed: The generator seed.
    """

    scene: SemanticScene
    network: RoadNetwork
    shapes: list[tuple[int, PartKind, Geom]]
    obstacles: list[Obstacle]
    traffic: Traffic
    seed: int

    @property
    def name(self) -> str:
        return self.scene.name


def street_name(seed: int) -> str:
    for split, seeds in SPLITS.items():
        if seed in seeds:
            return f"streets-{split}-{seed - seeds.start:05d}"
    return f"streets-seed-{seed}"


def generate_streets(seed: int, config: StreetConfig | None = None) -> StreetScene:
    """Generate a street scene from ``seed`` (world frame: z up, metres, road surface at z = 0).

    Args:
        seed: Non-negative int; the split a seed belongs to is in
            :data:`gpocc_env.scenes.procedural.SPLITS` (the same ranges as the indoor scenes).
        config: Generator knobs; ``StreetConfig()`` when omitted.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"generate_streets: seed must be a non-negative int, got {seed!r}")
    seed = int(seed)
    config = StreetConfig() if config is None else config
    rng = np.random.default_rng(seed)
    nbx, nby = (int(rng.integers(config.blocks[0], config.blocks[1] + 1)) for _ in range(2))
    xs = np.concatenate([[0.0], np.cumsum(rng.uniform(*config.block_size_m, size=nbx))])
    ys = np.concatenate([[0.0], np.cumsum(rng.uniform(*config.block_size_m, size=nby))])
    net = RoadNetwork(np.round(xs, 2), np.round(ys, 2), config.lane_width_m)
    m = config.margin_m
    bounds = np.array([[xs[0] - m, ys[0] - m], [xs[-1] + m, ys[-1] + m]])
    b = StreetBuilder()
    build_roads(b, net, config)
    interiors = [build_block(rng, b, cell, config) for cell in land_cells(net, bounds)]
    build_roadside(rng, b, net, config)
    n_parked = int(rng.integers(config.parked[0], config.parked[1] + 1))
    _park_on_sidewalk_bays(rng, b, net, config, n_parked)
    traffic = _traffic(rng, net, config, bounds)
    hw = net.half_width
    floor = [
        np.array([[xs[0] - hw, y - hw], [xs[-1] + hw, y - hw], [xs[-1] + hw, y + hw], [xs[0] - hw, y + hw]])
        for y in ys
    ] + [
        np.array([[x - hw, ys[0] - hw], [x + hw, ys[0] - hw], [x + hw, ys[-1] + hw], [x - hw, ys[-1] + hw]])
        for x in xs
    ]
    metadata = {
        "generator": "gpocc_env.scenes.streets",
        "generator_version": STREETS_VERSION,
        "seed": seed,
        "class_set": "outdoor",
        "config": json.loads(json.dumps(asdict(config))),
        "roads_x": net.xs.tolist(),
        "roads_y": net.ys.tolist(),
        "blocks": len(interiors),
    }
    scene = SemanticScene(
        parts=b.parts(), floor_polygons=floor, floor_z=0.0, name=street_name(seed), metadata=metadata
    )
    return StreetScene(scene, net, b.shapes, b.obstacles, traffic, seed)


def _park_on_sidewalk_bays(
    rng: np.random.Generator, b: StreetBuilder, net: RoadNetwork, config: StreetConfig, count: int
) -> None:
    """Parked motorcycles and bicycles on the sidewalks (cars park on the lots, off the lanes)."""
    hw, sw = net.half_width, config.sidewalk_width_m
    for _ in range(count):
        if rng.random() < 0.5:
            y = float(net.ys[int(rng.integers(len(net.ys)))]) + float(rng.choice([-1, 1])) * (hw + sw - 0.6)
            x = float(rng.uniform(net.xs[0], net.xs[-1]))
            if np.min(np.abs(net.xs - x)) < hw + sw + 1.5:
                continue
            b.add_actor(str(rng.choice(["bicycle", "motorcycle"])), x, y, 0.0)
        else:
            x = float(net.xs[int(rng.integers(len(net.xs)))]) + float(rng.choice([-1, 1])) * (hw + sw - 0.6)
            y = float(rng.uniform(net.ys[0], net.ys[-1]))
            if np.min(np.abs(net.ys - y)) < hw + sw + 1.5:
                continue
            b.add_actor(str(rng.choice(["bicycle", "motorcycle"])), x, y, np.pi / 2)


def _traffic(rng: np.random.Generator, net: RoadNetwork, config: StreetConfig, bounds: np.ndarray) -> Traffic:
    actors = []
    for _ in range(int(rng.integers(config.traffic[0], config.traffic[1] + 1))):
        name = str(rng.choice(MOVING_VEHICLES))
        path = net.lane_path(net.random_walk(rng, TRAFFIC_ROUTE_SEGMENTS))
        actors.append(
            MovingActor(
                name, path, float(rng.uniform(0, 0.25 * path.length)), float(rng.uniform(*SPEED_M_S[name]))
            )
        )
    hw, sw = net.half_width, config.sidewalk_width_m
    for _ in range(int(rng.integers(config.pedestrians[0], config.pedestrians[1] + 1))):
        # A loop round a block's sidewalk, walked either way.
        i = int(rng.integers(len(net.xs) - 1)) if len(net.xs) > 1 else 0
        j = int(rng.integers(len(net.ys) - 1)) if len(net.ys) > 1 else 0
        x0, x1 = net.xs[i] + hw + sw / 2, (net.xs[i + 1] if len(net.xs) > 1 else net.xs[i] + 30) - hw - sw / 2
        y0, y1 = net.ys[j] + hw + sw / 2, (net.ys[j + 1] if len(net.ys) > 1 else net.ys[j] + 30) - hw - sw / 2
        loop = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])
        if rng.random() < 0.5:
            loop = loop[::-1]
        path = Polyline.from_points(loop)
        actors.append(
            MovingActor(
                "pedestrian",
                path,
                float(rng.uniform(0, path.length)),
                float(rng.uniform(*SPEED_M_S["pedestrian"])),
                loop=True,
            )
        )
    return Traffic(actors)


def streets_for_split(split: str, index: int, config: StreetConfig | None = None) -> StreetScene:
    """The ``index``-th street scene of a named split (``"train"``, ``"val"``, ``"test"``)."""
    if split not in SPLITS:
        raise ValueError(f"streets_for_split: unknown split {split!r}; valid splits are {sorted(SPLITS)}")
    seeds = SPLITS[split]
    if not 0 <= index < len(seeds):
        raise ValueError(
            f"streets_for_split: index {index} out of range for split {split!r} (0..{len(seeds) - 1})"
        )
    return generate_streets(seeds[index], config)
