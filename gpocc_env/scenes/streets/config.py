"""Configuration of the procedural street generator (metres, counts, probabilities)."""

from __future__ import annotations

from dataclasses import dataclass

from gpocc_env.core.config import StrictConfig


@dataclass(frozen=True)
class StreetConfig(StrictConfig):
    """Knobs of :func:`~gpocc_env.scenes.streets.generate_streets`.

    Attributes:
        blocks: ``(min, max)`` city blocks along each axis; the roads are the lines between and around them.
        block_size_m: ``(min, max)`` distance between neighbouring road centrelines, metres.
        lane_width_m: Width of a lane; every road has one lane per direction (right-hand traffic).
        sidewalk_width_m: Sidewalk along both sides of every road, metres.
        curb_height_m: Height of the sidewalks above the road surface, metres.
        margin_m: Land beyond the outermost roads (buildings, terrain), metres.
        park_probability: Chance that a block is a park (terrain, trees, bushes) instead of buildings.
        lot_probability: Chance that a built block keeps a paved lot (``other_flat``) with parked vehicles.
        roadworks: ``(min, max)`` road segments that carry barriers and traffic cones.
        traffic: ``(min, max)`` vehicles moving along the lanes.
        pedestrians: ``(min, max)`` people walking along the sidewalks.
        parked: ``(min, max)`` vehicles parked on the lots and the road edges.
    """

    blocks: tuple[int, int] = (2, 3)
    block_size_m: tuple[float, float] = (40.0, 60.0)
    lane_width_m: float = 3.5
    sidewalk_width_m: float = 3.0
    curb_height_m: float = 0.15
    margin_m: float = 20.0
    park_probability: float = 0.25
    lot_probability: float = 0.4
    roadworks: tuple[int, int] = (1, 3)
    traffic: tuple[int, int] = (6, 12)
    pedestrians: tuple[int, int] = (8, 16)
    parked: tuple[int, int] = (6, 12)

    def __post_init__(self) -> None:
        for name in ("blocks", "roadworks", "traffic", "pedestrians", "parked"):
            lo, hi = getattr(self, name)
            if not (0 <= lo <= hi):
                raise ValueError(
                    f"StreetConfig.{name} must be (min, max) with 0 <= min <= max, got {(lo, hi)}"
                )
        if self.blocks[0] < 1:
            raise ValueError(f"StreetConfig.blocks must allow at least one block, got {self.blocks}")
        lo, hi = self.block_size_m
        road = 2 * self.lane_width_m + 2 * self.sidewalk_width_m
        if not (road + 10.0 <= lo <= hi):
            raise ValueError(
                f"StreetConfig.block_size_m must be (min, max) with min >= {road + 10.0:g} (road, sidewalks "
                f"and 10 m of land), got {(lo, hi)}"
            )
        for name in ("lane_width_m", "sidewalk_width_m", "curb_height_m", "margin_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"StreetConfig.{name} must be positive, got {getattr(self, name)}")
        if self.curb_height_m >= 0.25:
            raise ValueError(
                f"StreetConfig.curb_height_m must be < 0.25 (the ground stays in one 0.5 m voxel layer), "
                f"got {self.curb_height_m}"
            )
        for name in ("park_probability", "lot_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"StreetConfig.{name} must be in [0, 1], got {getattr(self, name)}")

    @property
    def road_half_width_m(self) -> float:
        """Half the carriageway (both lanes), metres."""
        return self.lane_width_m
