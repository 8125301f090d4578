"""Seeded procedural streets for the driving env: roads, lanes, intersections, blocks and traffic (outdoor classes).

Entry points: :func:`generate_streets` / :func:`streets_for_split` (seeded; the indoor generator's
train / val / test seed ranges), :class:`StreetScene`, the ground truth on the scene grid and the
ego-centred grid (:mod:`.ground_truth`).
"""

from gpocc_env.scenes.streets.config import StreetConfig
from gpocc_env.scenes.streets.ground_truth import EgoGridConfig, EgoGroundTruth, street_grid, voxelize_shapes
from gpocc_env.scenes.streets.network import Polyline, RoadNetwork
from gpocc_env.scenes.streets.splits import StreetScene, generate_streets, streets_for_split

__all__ = [
    "EgoGridConfig",
    "EgoGroundTruth",
    "Polyline",
    "RoadNetwork",
    "StreetConfig",
    "StreetScene",
    "generate_streets",
    "street_grid",
    "streets_for_split",
    "voxelize_shapes",
]
