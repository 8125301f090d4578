"""Typed configuration of ``GPOcc/Drive-v0`` (unknown keys are errors, checks in ``__post_init__``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from gpocc_env.core.config import StrictConfig, is_int
from gpocc_env.mappers.registry import mapper_names
from gpocc_env.render.config import RenderConfig
from gpocc_env.scenes.procedural.splits import SPLITS
from gpocc_env.scenes.streets.config import StreetConfig
from gpocc_env.scenes.streets.ground_truth import SMALL_SHAPE, SURROUNDOCC_SHAPE, EgoGridConfig

DriveMode = Literal["continuous", "lane_follow"]
DRIVE_OBS_KEYS: tuple[str, ...] = (
    "images",
    "depths",
    "pose",
    "speed",
    "route",
    "bev",
    "occupancy",
    "occupancy_gt",
)
DEFAULT_OBS_KEYS: tuple[str, ...] = ("images", "pose", "speed", "route", "bev")
EGO_GRID_PRESETS: dict[str, tuple[int, int, int]] = {"small": SMALL_SHAPE, "surroundocc": SURROUNDOCC_SHAPE}


@dataclass(frozen=True)
class SurroundCameraConfig(RenderConfig):
    """Every camera of the six-camera rig: a :class:`~gpocc_env.render.config.RenderConfig` (the
    project's one camera config) with the street scenes' defaults; each camera's field of view comes
    from the rig (:data:`gpocc_env.envs.drive.rig.NUSCENES_RIG`) and replaces ``hfov_deg``.

    Attributes:
        width: Image width of every camera, pixels.
        height: Image height, pixels.
        zfar: Far plane, metres (the 200 x 200 grid's corner is 71 m away).
        cull_tile_m: Frustum-culling cell, metres (8 m: the indoor 2 m costs more to test on streets).
    """

    width: int = 176
    height: int = 96
    zfar: float = 80.0
    cull_tile_m: float | None = 8.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.zfar > 1.0:
            raise ValueError(f"SurroundCameraConfig.zfar must be > 1 m, got {self.zfar}")


@dataclass(frozen=True)
class VehicleConfig(StrictConfig):
    """Attributes:
    mode: ``"continuous"`` (steering, throttle) or ``"lane_follow"`` (discrete speed commands, steering by
        a pure-pursuit follower of the route's lane).
    dt: Seconds per env step (0.5: the nuScenes keyframe rate, 2 Hz).
    substeps: Integration and collision substeps per env step.
    wheelbase: Metres.
    length: Footprint length, metres (a nuScenes car: 4.6 m).
    width: Footprint width, metres.
    max_speed: m/s.
    max_accel: m/s^2 at throttle +1.
    max_brake: m/s^2 at throttle -1.
    max_steer_deg: Steering angle at steering +-1, degrees.
    start_speed: m/s at reset.
    lookahead: Pure-pursuit lookahead, metres (``lane_follow``).
    """

    mode: DriveMode = "continuous"
    dt: float = 0.5
    substeps: int = 5
    wheelbase: float = 2.8
    length: float = 4.6
    width: float = 1.9
    max_speed: float = 12.0
    max_accel: float = 3.0
    max_brake: float = 6.0
    max_steer_deg: float = 35.0
    start_speed: float = 4.0
    lookahead: float = 6.0

    def __post_init__(self) -> None:
        if self.mode not in ("continuous", "lane_follow"):
            raise ValueError(f"VehicleConfig.mode must be 'continuous' or 'lane_follow', got {self.mode!r}")
        if not (is_int(self.substeps) and self.substeps >= 1):
            raise ValueError(f"VehicleConfig.substeps must be an int >= 1, got {self.substeps!r}")
        for f in (
            "dt",
            "wheelbase",
            "length",
            "width",
            "max_speed",
            "max_accel",
            "max_brake",
            "max_steer_deg",
            "lookahead",
        ):
            if not getattr(self, f) > 0:
                raise ValueError(f"VehicleConfig.{f} must be positive, got {getattr(self, f)}")
        if not 0 <= self.start_speed <= self.max_speed:
            raise ValueError(f"VehicleConfig.start_speed must be in [0, max_speed], got {self.start_speed}")


@dataclass(frozen=True)
class DriveRewardConfig(StrictConfig):
    """Weights of the reward terms (each reported in ``info["reward_terms"]``).

    Attributes:
        progress: Per metre of route progress this step.
        occupancy: Times the mapper's occupancy IoU (fraction) on the ego grid this step.
        collision: Added once when the vehicle collides or leaves the road (negative).
        step: Added every step.
    """

    progress: float = 0.1
    occupancy: float = 0.1
    collision: float = -10.0
    step: float = 0.0


@dataclass(frozen=True)
class DriveConfig(StrictConfig):
    """Everything ``GPOcc/Drive-v0`` is built from.

    Attributes:
        split: Street scenes are drawn from this split (``train`` / ``val`` / ``test``).
        scene_pool: Draw among the split's first ``scene_pool`` scenes (generated once, cached).
        scene_index: A fixed scene of the split instead (None: draw).
        streets: Generator knobs (:class:`StreetConfig`).
        route_segments: Road segments (intersection to intersection) of an episode's route.
        camera: Image size and far plane of the six cameras.
        vehicle: Dynamics and action mode.
        reward: Reward weights.
        mapper: ``"oracle"``, ``"backprojection"`` (:mod:`gpocc_env.mappers.surround`), ``"gpocc"`` (the
            learned GPOcc++ of :mod:`perception.drive.mapper`, registered by the perception package; the
            shipped checkpoint unless ``mapper_kwargs`` names one), None (no map: no
            ``bev`` / ``occupancy`` and no occupancy reward), or an object implementing the mapper
            protocol over the 17 outdoor classes.
        mapper_kwargs: Arguments of the named mapper.
        ego_grid: ``"small"`` (100 x 100 x 16, the default), ``"surroundocc"`` (the paper's 200 x 200 x 16
            at 0.5 m over [-50, 50] x [-50, 50] x [-5, 3] m), or an :class:`EgoGridConfig` / its dict.
        observation_keys: Keys of the observation dict (:data:`DRIVE_OBS_KEYS`).
        route_points: Waypoints of the ``route`` observation.
        route_spacing: Metres between them.
        info_metrics: Score the mapper (IoU / mIoU on the ego grid) in ``info`` every step.
        record_frames: Render depth and labels of every view even when no mapper or observation needs
            them (:attr:`DriveEnv.frames` then carries all three; the data builder sets it).
    """

    split: str = "train"
    scene_pool: int = 8
    scene_index: int | None = None
    streets: StreetConfig = field(default_factory=StreetConfig)
    route_segments: int = 6
    camera: SurroundCameraConfig = field(default_factory=SurroundCameraConfig)
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    reward: DriveRewardConfig = field(default_factory=DriveRewardConfig)
    mapper: Any = "oracle"
    mapper_kwargs: dict[str, Any] = field(default_factory=dict)
    ego_grid: Any = "small"
    observation_keys: tuple[str, ...] = DEFAULT_OBS_KEYS
    route_points: int = 10
    route_spacing: float = 2.0
    info_metrics: bool = True
    record_frames: bool = False

    def __post_init__(self) -> None:
        if self.split not in SPLITS:
            raise ValueError(f"DriveConfig.split must be one of {sorted(SPLITS)}, got {self.split!r}")
        if not (is_int(self.scene_pool) and self.scene_pool >= 1):
            raise ValueError(f"DriveConfig.scene_pool must be an int >= 1, got {self.scene_pool!r}")
        if self.scene_index is not None and not (
            is_int(self.scene_index) and 0 <= self.scene_index < len(SPLITS[self.split])
        ):
            raise ValueError(
                f"DriveConfig.scene_index must be None or an index of split {self.split!r}, got {self.scene_index!r}"
            )
        if not (is_int(self.route_segments) and self.route_segments >= 1):
            raise ValueError(f"DriveConfig.route_segments must be an int >= 1, got {self.route_segments!r}")
        keys = tuple(self.observation_keys)
        bad = sorted(set(keys) - set(DRIVE_OBS_KEYS))
        if bad or not keys or len(set(keys)) != len(keys):
            raise ValueError(
                f"DriveConfig.observation_keys: unknown or repeated keys {bad or keys}; valid keys are {list(DRIVE_OBS_KEYS)}"
            )
        object.__setattr__(self, "observation_keys", keys)
        if self.mapper is None and {"bev", "occupancy"} & set(keys):
            raise ValueError(
                "DriveConfig: observation keys 'bev' / 'occupancy' need a mapper; set mapper='oracle' or drop them"
            )
        if isinstance(self.mapper, str) and self.mapper not in mapper_names("street"):
            raise ValueError(
                f"DriveConfig.mapper must be one of {list(mapper_names('street'))}, None or a mapper object, "
                f"got {self.mapper!r}"
            )
        grid = self.ego_grid
        if isinstance(grid, str):
            if grid not in EGO_GRID_PRESETS:
                raise ValueError(
                    f"DriveConfig.ego_grid must be one of {sorted(EGO_GRID_PRESETS)} or an EgoGridConfig, got {grid!r}"
                )
            grid = EgoGridConfig(shape=EGO_GRID_PRESETS[grid])
        elif isinstance(grid, dict):
            grid = EgoGridConfig.from_dict(grid)
        elif not isinstance(grid, EgoGridConfig):
            raise ValueError(
                f"DriveConfig.ego_grid must be a preset name, a dict or an EgoGridConfig, got {grid!r}"
            )
        object.__setattr__(self, "ego_grid", grid)
        if not (is_int(self.route_points) and self.route_points >= 1) or not self.route_spacing > 0:
            raise ValueError("DriveConfig: route_points must be an int >= 1 and route_spacing positive")
