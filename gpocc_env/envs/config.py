"""Typed configuration of ``GPOcc/Explore-v0``: cameras, observations, rewards and the whole env.

Every config is a frozen dataclass checked in ``__post_init__``; ``from_dict`` (from
:class:`~gpocc_env.core.config.StrictConfig`) rejects unknown keys, naming them and the valid ones.
``gymnasium.make("GPOcc/Explore-v0", camera={"width": 64, "height": 64})`` goes through it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from gpocc_env.agent.config import AgentConfig, MotionConfig
from gpocc_env.core.config import StrictConfig, is_int, is_number
from gpocc_env.core.grid import LOCAL_GRID_SHAPE, VOXEL_SIZE
from gpocc_env.render.config import CameraConfig
from gpocc_env.scenes.scene import SemanticScene
from gpocc_env.voxels.trace import RayCastConfig

TraceBackend = Literal["gl", "numpy"]
ObservationKey = Literal["rgb", "depth", "pose", "map", "occupancy", "coverage"]
OBSERVATION_KEYS: tuple[str, ...] = ("rgb", "depth", "pose", "map", "occupancy", "coverage")
MapChannel = Literal["occupied", "explored", "trajectory", "agent"]
MAP_CHANNELS: tuple[str, ...] = ("occupied", "explored", "trajectory", "agent")
CoverageKind = Literal["area", "volume"]
Split = Literal["train", "val", "test"]
ImageLayout = Literal["hwc", "chw"]


@dataclass(frozen=True)
class ObservationConfig(StrictConfig):
    """Which observation keys the env returns and their sizes.

    Attributes:
        keys: Any of ``rgb, depth, pose, map, occupancy, coverage``. None: ``rgb, pose, coverage``
            plus ``map`` when the env has a mapper. With several cameras ``rgb`` / ``depth`` become
            ``rgb_0 .. rgb_{n-1}`` / ``depth_0 ..``. ``depth`` (float32 metres, ``[H, W, 1]``) is
            there on request only: every default key follows the image and vector conventions of
            Gymnasium's and stable-baselines3's ``check_env`` (uint8 images in [0, 255], 1D vectors),
            so that SB3's ``MultiInputPolicy`` sees each one as what it is; a float image is neither,
            and SB3's ``CombinedExtractor`` would flatten it into one MLP input per pixel. Policies
            that want depth ask for it and read it with an image encoder
            (:class:`agents.sb3.features.ExploreFeaturesExtractor` does, scaled by ``zfar``).
        map_size: Side of the egocentric top-down map, cells.
        map_cell_m: Cell of the map, metres (64 x 0.1 m = a 6.4 m window).
        map_channels: Channels of the map, any of ``occupied, explored, trajectory, agent``.
        occupancy_shape: Voxels of the egocentric 3D class-id grid (Occ-ScanNet local grid, 0.08 m voxels).
        image_layout: Layout of ``rgb``, ``depth`` and ``map``: ``"hwc"`` (channels last, Gymnasium's
            convention; SB3 transposes every image key itself) or ``"chw"`` (channels first, for own
            PyTorch policies). One switch for all three because SB3's ``VecTransposeImage`` cannot
            handle a ``Dict`` that mixes channel-last and channel-first images.
    """

    keys: tuple[ObservationKey, ...] | None = None
    map_size: int = 64
    map_cell_m: float = 0.1
    map_channels: tuple[MapChannel, ...] = ("occupied", "explored", "trajectory")
    occupancy_shape: tuple[int, int, int] = LOCAL_GRID_SHAPE
    image_layout: ImageLayout = "hwc"

    def __post_init__(self) -> None:
        if self.image_layout not in ("hwc", "chw"):
            raise ValueError(
                f"ObservationConfig.image_layout must be 'hwc' or 'chw', got {self.image_layout!r}"
            )
        if self.keys is not None:
            keys = tuple(self.keys)
            bad = [k for k in keys if k not in OBSERVATION_KEYS]
            if bad or not keys or len(set(keys)) != len(keys):
                raise ValueError(
                    f"ObservationConfig.keys: unknown or repeated key(s) {bad or keys}; valid keys are "
                    f"{list(OBSERVATION_KEYS)} (non-empty, each once)"
                )
            object.__setattr__(self, "keys", keys)
        channels = tuple(self.map_channels)
        bad = [c for c in channels if c not in MAP_CHANNELS]
        if bad or not channels:
            raise ValueError(
                f"ObservationConfig.map_channels: unknown {bad}; valid channels are {list(MAP_CHANNELS)}"
            )
        object.__setattr__(self, "map_channels", channels)
        if not (is_int(self.map_size) and self.map_size >= 8):
            raise ValueError(f"ObservationConfig.map_size must be an int >= 8, got {self.map_size!r}")
        if not self.map_cell_m > 0:
            raise ValueError(f"ObservationConfig.map_cell_m must be positive, got {self.map_cell_m}")
        shape = tuple(int(s) for s in self.occupancy_shape)
        if len(shape) != 3 or min(shape) <= 0:
            raise ValueError(
                f"ObservationConfig.occupancy_shape must be 3 positive ints, got {self.occupancy_shape}"
            )
        object.__setattr__(self, "occupancy_shape", shape)


@dataclass(frozen=True)
class RewardConfig(StrictConfig):
    """Reward terms and their weights; a term with weight 0 is off and not computed.

    ``reward = coverage * d(explored) + occupancy * d(IoU) + embodied * d(observed IoU)
    - collision * [collided] - step``; each weighted term is reported in ``info["reward_terms"]``
    (the terms: :mod:`gpocc_env.envs.rewards`).

    Attributes:
        coverage: Weight of the coverage increase (Active Neural SLAM: 0.02 per m^2 of explored floor).
        coverage_kind: ``"area"`` (explored floor, m^2) or ``"volume"`` (observed volume, m^3).
        occupancy: Weight of the increase of the mapper's scene-level IoU (whole ground-truth scene grid).
        embodied: Weight of the increase of the mapper's IoU on the voxels observed so far (the
            embodied protocol's IoU; privileged, meaningful with a learned mapper).
        collision: Penalty of a step whose motion was blocked.
        step: Penalty of every step.
    """

    coverage: float = 0.02
    coverage_kind: CoverageKind = "area"
    occupancy: float = 0.0
    embodied: float = 0.0
    collision: float = 0.0
    step: float = 0.0

    def __post_init__(self) -> None:
        if self.coverage_kind not in ("area", "volume"):
            raise ValueError(
                f"RewardConfig.coverage_kind must be 'area' or 'volume', got {self.coverage_kind!r}"
            )
        for name in ("coverage", "occupancy", "embodied", "collision", "step"):
            v = getattr(self, name)
            if not (is_number(v) and math.isfinite(v)):
                raise ValueError(f"RewardConfig.{name} must be a finite number, got {v!r}")


@dataclass(frozen=True)
class ExploreConfig(StrictConfig):
    """Everything that defines an ``ExploreEnv`` (see its class docstring for the meaning of each part).

    Attributes:
        scene: A :class:`SemanticScene`, a bundled scene name, a scene file path, ``"split:index"``, or None
            to draw a procedural scene from ``split`` at every reset.
        scene_options: How scene files are read: the fields of
            :class:`~gpocc_env.scenes.loaders.SceneLoadOptions` (``format``, ``up_axis``, ``unit_scale``,
            ``label_field``, ``extra_rules``, ``unknown``, ``class_map``, ``unlabelled``,
            ``category_mapping``); a reset's ``options={"scene_options": {...}}`` replaces them.
        split: Split the scenes are drawn from when ``scene`` is None.
        scene_pool: Draw only among the first ``scene_pool`` scenes of ``split`` (None: the whole split). A new
            procedural scene costs seconds to generate and voxelize; up to 16 pooled scenes stay cached, so
            resets become fast once each has been seen.
        mapper: ``"oracle"``, ``"gpocc"``, None (no perception) or a mapper object (gpocc_env.mappers).
        mapper_kwargs: Constructor arguments of the named mapper.
        agent: The agent's body.
        motion: The action space and how actions move the agent.
        camera: The camera rig.
        observation: Observation keys and sizes.
        reward: Reward terms and weights.
        coverage_target: End the episode (``terminated``) once the explored floor ratio reaches this; None: never.
        info_metrics: Add the mapper's scene-level ``iou`` / ``miou`` (on the observed voxels) to ``info`` every step.
        voxel_size: Voxel of the scene grid, metres.
        coverage_cell_m: Cell of the explored-area raster, metres (Active Neural SLAM: 0.05).
        raycast: How the env's frame trace traces each depth frame (coverage; the oracle mapper when
            its own ray-cast config is the same).
        trace_backend: Where frames are traced for coverage and the oracle mapper: ``"gl"`` (a compute
            shader on the frame just drawn, :mod:`gpocc_env.voxels.trace.gl`; needs the direct render
            path and GL 4.3, else it falls back to numpy with a warning) or ``"numpy"`` (the reference,
            :mod:`gpocc_env.voxels.trace.reference`). Both give the same map up to float rounding at voxel faces.
        task: What the episode rewards and when it ends: a name of :data:`gpocc_env.envs.tasks.TASKS`
            (``"explore"``, the default: the weighted ``reward`` terms, ``coverage_target``;
            ``"coverage_target"``: a sparse success reward) or a :class:`~gpocc_env.envs.tasks.Task`.
        task_kwargs: Keyword arguments of the named task's class.
        start_clearance_m: Random start poses keep at least this much extra distance from obstacles, metres.
    """

    scene: SemanticScene | str | None = None
    scene_options: Mapping[str, Any] | None = None
    split: Split = "train"
    scene_pool: int | None = None
    mapper: Any = "oracle"
    mapper_kwargs: Mapping[str, Any] | None = None
    agent: AgentConfig = field(default_factory=AgentConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    coverage_target: float | None = None
    info_metrics: bool = False
    voxel_size: float = VOXEL_SIZE
    coverage_cell_m: float = 0.05
    raycast: RayCastConfig = field(default_factory=RayCastConfig)
    trace_backend: TraceBackend = "gl"
    start_clearance_m: float = 0.1
    task: Any = "explore"
    task_kwargs: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.split not in ("train", "val", "test"):
            raise ValueError(f"ExploreConfig.split must be 'train', 'val' or 'test', got {self.split!r}")
        if self.scene is not None and not isinstance(self.scene, SemanticScene | str):
            raise TypeError(
                f"ExploreConfig.scene must be a SemanticScene, a name / path / 'split:index' string or None, "
                f"got {type(self.scene).__name__}"
            )
        if self.scene_options is not None and not isinstance(self.scene_options, Mapping):
            raise TypeError(
                f"ExploreConfig.scene_options must be a mapping (SceneLoadOptions fields) or None, "
                f"got {type(self.scene_options).__name__}"
            )
        if self.scene_pool is not None and not (is_int(self.scene_pool) and self.scene_pool >= 1):
            raise ValueError(
                f"ExploreConfig.scene_pool must be a positive int or None, got {self.scene_pool!r}"
            )
        if self.coverage_target is not None and not 0.0 < self.coverage_target <= 1.0:
            raise ValueError(
                f"ExploreConfig.coverage_target must be in (0, 1] or None, got {self.coverage_target}"
            )
        if not self.voxel_size > 0 or not self.coverage_cell_m > 0:
            raise ValueError("ExploreConfig: voxel_size and coverage_cell_m must be positive")
        if self.trace_backend not in ("gl", "numpy"):
            raise ValueError(
                f"ExploreConfig.trace_backend must be 'gl' or 'numpy', got {self.trace_backend!r}"
            )
        if self.start_clearance_m < 0:
            raise ValueError(f"ExploreConfig.start_clearance_m must be >= 0, got {self.start_clearance_m}")
        if isinstance(self.raycast, Mapping):
            object.__setattr__(self, "raycast", RayCastConfig(**self.raycast))
        if self.task_kwargs is not None and not isinstance(self.task_kwargs, Mapping):
            raise TypeError(
                f"ExploreConfig.task_kwargs must be a mapping or None, got {type(self.task_kwargs)}"
            )
        if self.mapper_kwargs is not None and not isinstance(self.mapper_kwargs, Mapping):
            raise TypeError(
                f"ExploreConfig.mapper_kwargs must be a mapping or None, got {type(self.mapper_kwargs)}"
            )
        if self.mapper is None and self.observation.keys is not None:
            needs = [k for k in self.observation.keys if k in ("map", "occupancy")]
            if needs:
                raise ValueError(
                    f"ExploreConfig: observation key(s) {needs} need a mapper, but mapper=None; set mapper='oracle'"
                )
        if self.mapper is None and (
            self.reward.occupancy != 0.0 or self.reward.embodied != 0.0 or self.info_metrics
        ):
            raise ValueError(
                "ExploreConfig: the occupancy and embodied rewards and info_metrics need a mapper, but mapper=None"
            )

    def resolved_keys(self) -> tuple[str, ...]:
        """The observation keys in use (the default depends on whether there is a mapper)."""
        if self.observation.keys is not None:
            return tuple(self.observation.keys)
        keys = ["rgb", "pose", "coverage"]  # depth on request (ObservationConfig.keys)
        if self.mapper is not None:
            keys.insert(2, "map")
        return tuple(keys)
