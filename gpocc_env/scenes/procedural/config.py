"""Configuration of the procedural indoor-scene generator (sizes in metres, world frame z up)."""

from __future__ import annotations

from dataclasses import dataclass

from gpocc_env.core.config import StrictConfig


def _check_range(name: str, lo_hi: tuple[float, float], minimum: float = 0.0) -> None:
    lo, hi = lo_hi
    if not (minimum <= lo <= hi):
        raise ValueError(f"GeneratorConfig.{name} must satisfy {minimum} <= min <= max, got {lo_hi}")


@dataclass(frozen=True)
class GeneratorConfig(StrictConfig):
    """Knobs of :func:`gpocc_env.scenes.procedural.generate_scene`.

    Attributes:
        room_count_weights: Relative probability of a layout with 1, 2, 3, 4 rooms.
        single_room_width: ``(min, max)`` x extent of a one-room layout (the brief: 3 x 3 up to 8 x 6 m).
        single_room_depth: ``(min, max)`` y extent of a one-room layout.
        min_room_side: Shortest interior side a room of a multi-room layout may have.
        max_room_side: Longest side a room of a multi-room layout may have.
        height: ``(min, max)`` floor-to-ceiling height.
        wall_thickness: Thickness of every wall (the brief fixes 0.1 m).
        slab_thickness: Thickness of the floor and ceiling slabs.
        door_width: ``(min, max)`` width of a door opening between rooms.
        door_height: Height of a door opening.
        window_probability: Chance that an outside wall segment longer than 2 m gets a window.
        window_width: ``(min, max)`` window width.
        window_sill: ``(min, max)`` height of the window's bottom edge.
        window_height: ``(min, max)`` window height (clipped below the ceiling).
        door_clearance: Depth of the furniture-free zone in front of each door, inside each room.
        agent_radius: Radius of the walking agent used by the free-path check.
        textured_floor_probability: Chance that a room's floor carries a wood or tile texture.
        textured_wall_probability: Chance that a room's walls carry a wallpaper stripe texture.
        texture_size: Edge length, in pixels, of the generated textures (kept small).
        cylinder_sections: Segments of every cylinder (lamps, legs of round tables, vases).
        max_small_objects_per_surface: Upper bound of small objects on one table / shelf / cabinet.
        floor_objects: ``(min, max)`` small objects (boxes, plants, bins) on the floor of a room.
    """

    room_count_weights: tuple[float, float, float, float] = (0.35, 0.25, 0.2, 0.2)
    single_room_width: tuple[float, float] = (3.0, 8.0)
    single_room_depth: tuple[float, float] = (3.0, 6.0)
    min_room_side: float = 3.0
    max_room_side: float = 8.0
    height: tuple[float, float] = (2.5, 3.2)
    wall_thickness: float = 0.1
    slab_thickness: float = 0.1
    door_width: tuple[float, float] = (0.85, 1.1)
    door_height: float = 2.1
    window_probability: float = 0.6
    window_width: tuple[float, float] = (0.8, 1.8)
    window_sill: tuple[float, float] = (0.75, 1.0)
    window_height: tuple[float, float] = (1.0, 1.4)
    door_clearance: float = 1.0
    agent_radius: float = 0.2
    textured_floor_probability: float = 0.6
    textured_wall_probability: float = 0.25
    texture_size: int = 64
    cylinder_sections: int = 12
    max_small_objects_per_surface: int = 4
    floor_objects: tuple[int, int] = (1, 3)

    def __post_init__(self) -> None:
        if len(self.room_count_weights) != 4 or min(self.room_count_weights) < 0:
            raise ValueError(
                f"GeneratorConfig.room_count_weights must be 4 non-negative weights, got {self.room_count_weights}"
            )
        if sum(self.room_count_weights) <= 0:
            raise ValueError("GeneratorConfig.room_count_weights must not all be zero")
        for name in ("single_room_width", "single_room_depth", "height", "door_width", "window_width"):
            _check_range(name, getattr(self, name), minimum=1e-3)
        _check_range("window_sill", self.window_sill)
        _check_range("window_height", self.window_height, minimum=0.1)
        if not (2.0 <= self.min_room_side <= self.max_room_side):
            raise ValueError(
                f"GeneratorConfig: need 2 <= min_room_side <= max_room_side, got "
                f"{self.min_room_side}, {self.max_room_side}"
            )
        if min(self.single_room_width[0], self.single_room_depth[0]) < 2.0:
            raise ValueError("GeneratorConfig: a single room must be at least 2 m on each side")
        if not (0.02 <= self.wall_thickness <= 0.5) or not (0.02 <= self.slab_thickness <= 0.5):
            raise ValueError("GeneratorConfig: wall_thickness and slab_thickness must be in [0.02, 0.5] m")
        if not (1.5 <= self.door_height < self.height[0]):
            raise ValueError(
                f"GeneratorConfig.door_height must be in [1.5, height min), got {self.door_height}"
            )
        if self.door_width[1] + 0.4 > self.min_room_side:
            raise ValueError("GeneratorConfig.door_width is too wide for min_room_side")
        for name in ("window_probability", "textured_floor_probability", "textured_wall_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"GeneratorConfig.{name} must be a probability in [0, 1]")
        if not (8 <= self.texture_size <= 512):
            raise ValueError(f"GeneratorConfig.texture_size must be in [8, 512] px, got {self.texture_size}")
        if not (3 <= self.cylinder_sections <= 64):
            raise ValueError("GeneratorConfig.cylinder_sections must be in [3, 64]")
        if self.max_small_objects_per_surface < 0 or not (
            0 <= self.floor_objects[0] <= self.floor_objects[1]
        ):
            raise ValueError("GeneratorConfig: object counts must be non-negative ranges")
        if not (0.05 <= self.agent_radius <= 0.5) or self.door_clearance < 0:
            raise ValueError("GeneratorConfig: agent_radius must be in [0.05, 0.5] and door_clearance >= 0")
