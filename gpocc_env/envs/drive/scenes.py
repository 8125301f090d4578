"""Street scenes for the driving env, generated and voxelised once per process (a small LRU)."""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.scenes.procedural.splits import SPLITS
from gpocc_env.scenes.streets import StreetConfig, StreetScene, generate_streets, street_grid, voxelize_shapes
from gpocc_env.scenes.streets.ground_truth import EgoGroundTruth

_CACHE_SIZE = 8
_cache: OrderedDict[tuple[int, StreetConfig], LoadedStreets] = OrderedDict()


@dataclass(eq=False)
class LoadedStreets:
    """A street scene with its static ground truth.

    Attributes:
        streets: The generated scene.
        grid: Its world-aligned 0.5 m scene grid.
        labels: ``[X, Y, Z]`` uint8 static labels on ``grid`` (read-only).
        ground_truth: The ego-grid sampler over them.
    """

    streets: StreetScene
    grid: VoxelGridSpec
    labels: np.ndarray
    ground_truth: EgoGroundTruth


def load_streets(split: str, index: int, config: StreetConfig) -> LoadedStreets:
    """The ``index``-th street scene of ``split``, voxelised (cached per process)."""
    seed = SPLITS[split][index]
    key = (seed, config)
    hit = _cache.get(key)
    if hit is not None:
        _cache.move_to_end(key)
        return hit
    streets = generate_streets(seed, config)
    grid = street_grid(streets.scene.bounds[:, :2])
    labels = voxelize_shapes(streets.shapes, grid)
    labels.setflags(write=False)
    loaded = LoadedStreets(streets, grid, labels, EgoGroundTruth(grid, labels))
    _cache[key] = loaded
    while len(_cache) > _CACHE_SIZE:
        _cache.popitem(last=False)
    return loaded
