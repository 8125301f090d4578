"""``GPOcc/Explore-v0``: embodied exploration that scores occupancy perception."""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gpocc_env.agent.collision import NavigationGrid, navigation_grid
from gpocc_env.agent.motion import (
    AgentPose,
    action_table,
    apply_motion,
    wrap_angle,
)
from gpocc_env.core.grid import local_grid_for_pose
from gpocc_env.envs.config import ExploreConfig
from gpocc_env.envs.coverage import CoverageStats, CoverageTracker
from gpocc_env.envs.inputs import check_reset_options, parse_action, parse_start_pose
from gpocc_env.envs.observations import (
    EgocentricMapSampler,
    TrajectoryRaster,
    build_observation_space,
    egocentric_map,
    image_keys,
    relative_pose,
)
from gpocc_env.envs.render_composite import CompositeRenderer
from gpocc_env.envs.rewards import RewardCalculator
from gpocc_env.envs.scene_source import SceneGroundTruth, SceneSource, scene_ground_truth
from gpocc_env.envs.topdown import z_band_slice
from gpocc_env.mappers.factory import make_mapper
from gpocc_env.mappers.oracle import OracleMapper
from gpocc_env.mappers.protocol import Frame, occupancy_labels
from gpocc_env.metrics.running import RunningConfusion
from gpocc_env.scenes.scene import SemanticScene

if TYPE_CHECKING:
    from gpocc_env.render.voxel_trace import GLVoxelTrace

logger = logging.getLogger(__name__)


class ExploreEnv(gym.Env):
    """Explore an indoor scene while a mapper builds its semantic 3D occupancy.

    A cylinder agent walks the navigable floor of a semantic scene (procedural or from a file) and
    sees it through one or several posed RGB-D cameras rendered headless. Each step the frames go to
    a mapper (``"oracle"``: rendered depth + labels back-projected; ``"gpocc"``: the learned GPOcc++;
    or None) whose occupancy feeds the ``map`` / ``occupancy`` observations, the occupancy reward and
    the IoU / mIoU metrics against the voxelised ground truth (docs/architecture.md; paper Sec. "Embodied").

    ## Action space

    ``Discrete(3)`` by default (``MotionConfig``; Habitat's defaults with a 30 deg turn):

    | index | action | effect |
    | --- | --- | --- |
    | 0 | ``move_forward`` | ``forward_m`` (0.25 m) along the heading; slides along obstacles |
    | 1 | ``turn_left`` | ``+turn_deg`` (30 deg; 10 for Habitat parity) about +z |
    | 2 | ``turn_right`` | ``-turn_deg`` |
    | 3, 4 | ``look_up`` / ``look_down`` | with ``look_actions=True``: pitch +/- ``tilt_deg`` (15), clamped to +/- ``max_pitch_deg`` |
    | last | ``stop`` | with ``stop_action=True``: ends the episode |

    ``mode="continuous"``: ``Box(-1, 1, (2,), float32)`` = (forward speed, yaw rate) as fractions of
    ``forward_m`` per step (negative backs up) and ``turn_deg`` per step (positive turns left).

    ## Observation space

    A ``Dict`` with the keys of ``observation.keys`` (default ``rgb, pose, map, coverage``; ``depth``
    and ``occupancy`` on request):

    | key | dtype, shape | units, frame |
    | --- | --- | --- |
    | ``rgb`` | uint8 ``(H, W, 3)`` | colour, camera 0 (``rgb_i`` per camera with a rig) |
    | ``depth`` | float32 ``(H, W, 1)`` | z-depth along the optical axis, metres, 0 = nothing within ``zfar`` |
    | ``pose`` | float32 ``(4,)`` | x ahead, y left (m) in the episode-start frame; yaw (rad, CCW, relative to the start, [-pi, pi)); pitch (rad, up > 0) |
    | ``map`` | uint8 ``(S, S, C)`` | egocentric top-down map of the mapper, agent at the centre facing row 0; channels ``occupied`` (class in the agent's height band), ``explored`` (observed, free), ``trajectory``; 0 / 255; 64 x 64 cells of 0.1 m |
    | ``occupancy`` | uint8 ``(60, 60, 36)`` | mapper class ids on camera 0's Occ-ScanNet local grid (x ahead, y left, z up from the floor; 0.08 m) |
    | ``coverage`` | float32 ``(1,)`` | explored floor ratio |

    ``observation={"image_layout": "chw"}`` makes rgb, depth and map channel-first, all together: SB3's
    ``VecTransposeImage`` fails on a ``Dict`` that mixes the two layouts, so there is one switch.
    Defaults: 128 x 128 images, HFOV 90 deg, one camera at 1.5 m. ``camera.num_cameras=4`` gives a
    4-camera indoor rig (yaw offsets 0, 90, 180, 270 deg), all frames handed to the mapper together
    (the paper's multi-view setting, six nuScenes surround cameras, is ``GPOcc/Drive-v0``).

    ## Rewards

    Weighted terms (``RewardConfig``), each reported in ``info["reward_terms"]``; the reward is their sum:
    ``coverage`` (0.02 per m^2 of newly explored floor, Active Neural SLAM; or per m^3 of observed volume),
    ``occupancy`` (increase of the mapper's scene-level IoU over the whole ground-truth grid; off by default),
    ``collision`` (penalty when the motion was blocked; off) and ``step`` (per-step penalty; off).

    ## Starting state

    ``reset(seed=..., options={"scene": ..., "scene_options": {...}, "start_pose": (x, y, yaw[, pitch])})``.
    The scene is the option's (a :class:`SemanticScene`, bundled name, file path or ``"split:index"``;
    a file is read with ``scene_options``, else the env's ``scene_options``), else the env's
    fixed ``scene``, else a procedural scene drawn from ``split`` (``scene_pool=N``: among its first N,
    cached, for fast resets). The start pose is the option's
    (world metres / radians; must be navigable) or a uniform navigable cell of the largest connected
    free region, at least ``start_clearance_m`` from obstacles, with a uniform heading, level camera.
    All randomness comes from ``self.np_random``.

    ## Episode end

    Terminated on ``stop`` (when enabled) or when the explored ratio reaches ``coverage_target``;
    truncated after ``max_episode_steps`` (500 through registration).

    ## Info

    ``explored_area_m2``, ``explored_ratio``, ``observed_volume_m3``, ``collisions`` (this episode),
    ``collided`` (this step), ``reward_terms``, ``scene``; with ``info_metrics=True`` also ``iou`` and
    ``miou`` of the mapper on the voxels observed so far (embodied protocol) and ``scene_iou`` on the
    whole scene grid.

    ## Arguments

    ``gymnasium.make("GPOcc/Explore-v0", render_mode=None, **fields)``, ``fields`` being those of
    :class:`~gpocc_env.envs.config.ExploreConfig` (sub-configs as dicts: ``camera={"width": 64}``),
    or ``config=ExploreConfig(...)``. Unknown fields are errors listing the valid ones.
    ``render_mode="rgb_array"``: :meth:`render` returns camera view | mapper map | ground-truth map.
    ``trace_backend="gl"`` (default) traces each frame for coverage and the oracle in a compute
    shader right after drawing it (:mod:`gpocc_env.render.voxel_trace`); ``"numpy"`` runs the
    reference trace (:mod:`gpocc_env.mappers.raycast`), the same map up to float rounding.

    ## Version history

    - v0: initial release (discrete / continuous motion, oracle mapper, coverage and occupancy rewards);
      before its first tagged release the oracle's per-voxel class changed from "latest hit" to the
      voxelizer's priority rule, and frames are traced on the GL side by default; ``depth`` left the
      default keys (float32 metres is no image for SB3's checker and policies; ask for it by name);
      with ``mapper="gpocc"`` the scores of every step come from the running occupancy field;
      ``scene_options`` (and the reset option of that name) carry the scene loader's options, and a
      scene file that cannot be loaded raises ``SceneLoadError`` (missing, unreadable, unlabelled,
      implausible) instead of a plain ``ValueError``.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        render_mode: str | None = None,
        config: ExploreConfig | Mapping[str, Any] | None = None,
        **fields: Any,
    ) -> None:
        if config is not None and fields:
            raise ValueError(
                f"ExploreEnv: pass either config or ExploreConfig fields {sorted(fields)} as keyword arguments, not both"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"ExploreEnv: render_mode must be None or one of {self.metadata['render_modes']}"
            )
        self.config = ExploreConfig.from_dict(config if config is not None else fields)
        self.render_mode = render_mode
        cfg = self.config
        self.mapper = make_mapper(cfg.mapper, **dict(cfg.mapper_kwargs or {}))
        self.keys = cfg.resolved_keys()
        self._actions = action_table(cfg.motion)
        if cfg.motion.mode == "discrete":
            self.action_space: spaces.Space = spaces.Discrete(len(self._actions))
        else:
            self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = build_observation_space(self.keys, cfg.camera, cfg.observation)
        self._rgb_keys, self._depth_keys = image_keys(cfg.camera)
        self._map_sampler = EgocentricMapSampler(cfg.observation.map_size, cfg.observation.map_cell_m)
        self._source = SceneSource(cfg.scene, cfg.split, cfg.scene_pool, options=cfg.scene_options)
        self._rewards = RewardCalculator(cfg.reward)
        self._composite = CompositeRenderer()
        # Built lazily at the first reset, in the process that steps the env (vector-env workers).
        self._renderer: Any = None
        self._trace: GLVoxelTrace | None = None
        self._scene: SemanticScene | None = None
        self._gt: SceneGroundTruth | None = None
        self._nav: NavigationGrid | None = None
        self._coverage: CoverageTracker | None = None
        self._trajectory: TrajectoryRaster | None = None
        self._pose: AgentPose | None = None
        self._start: AgentPose | None = None
        self._frames: list[Frame] = []
        # The mapper's scores, updated from the voxels that changed (gpocc_env/metrics/running.py).
        self._scored_observed: RunningConfusion | None = None  # embodied: the voxels observed so far
        self._scored_scene: RunningConfusion | None = None  # the whole scene grid (occupancy reward)
        self._steps = 0
        self._collisions = 0

    # --- properties ---------------------------------------------------------------------------
    @property
    def scene(self) -> SemanticScene | None:
        """The current episode's scene (None before the first reset)."""
        return self._scene

    @property
    def agent_pose(self) -> AgentPose | None:
        return self._pose

    @property
    def navigation(self) -> NavigationGrid | None:
        return self._nav

    @property
    def ground_truth(self) -> SceneGroundTruth | None:
        return self._gt

    @property
    def action_names(self) -> tuple[str, ...]:
        return tuple(a.name.lower() for a in self._actions)

    # --- gymnasium API ------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        options = check_reset_options(options)
        scene = self._source.get(self.np_random, options.get("scene"), options.get("scene_options"))
        if scene is not self._scene:
            self._setup_scene(scene)
        assert self._nav is not None and self._coverage is not None and self._trajectory is not None
        self._pose = self._start_pose(options.get("start_pose"))
        self._start = self._pose
        self._steps = 0
        self._collisions = 0
        self._coverage.reset()
        self._trajectory.reset(self._pose.xy)
        self._scored_observed.reset()  # type: ignore[union-attr]
        self._scored_scene.reset()  # type: ignore[union-attr]
        if self.mapper is not None:
            self.mapper.reset(self._gt.grid)  # type: ignore[union-attr]
        self._frames = self._capture()
        self._perceive(self._frames)
        stats = self._coverage.stats()
        self._rewards.reset(
            self._coverage_value(stats), self._scene_iou() if self._rewards.needs_iou else 0.0
        )
        return self._observation(stats), self._info(stats, {}, collided=False)

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._pose is None:
            raise RuntimeError("ExploreEnv.step: call reset() first")
        command = parse_action(action, self.action_space, self._actions, self.config.motion)
        collided = False
        if not command.stop:
            result = apply_motion(self._pose, command, self._nav, self.config.motion)  # type: ignore[arg-type]
            collided = result.collided
            self._pose = result.pose
            self._collisions += int(collided)
            self._trajectory.add(self._pose.xy)  # type: ignore[union-attr]
            self._frames = self._capture()
            self._perceive(self._frames)
        self._steps += 1
        stats = self._coverage.stats()  # type: ignore[union-attr]
        iou = self._scene_iou() if self._rewards.needs_iou else None
        terms = self._rewards.step(self._coverage_value(stats), iou, collided)
        reward = float(sum(terms.values()))
        target = self.config.coverage_target
        terminated = bool(command.stop or (target is not None and stats.explored_ratio >= target))
        return self._observation(stats), reward, terminated, False, self._info(stats, terms, collided)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn(
                "ExploreEnv.render: render_mode is None; make the env with render_mode='rgb_array'"
            )
            return None
        if self._pose is None:
            raise RuntimeError("ExploreEnv.render: call reset() first")
        pred = obs = None
        if self.mapper is not None:
            pred, obs = occupancy_labels(self.mapper), self.mapper.observed()
        return self._composite.draw(
            self._frames[0].rgb,
            self._gt.grid,  # type: ignore[union-attr]
            self._gt.labels,  # type: ignore[union-attr]
            pred,
            obs,
            self._trajectory.points,  # type: ignore[union-attr]
            self._pose,
        )

    def close(self) -> None:
        self._unbind_trace()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self.mapper is not None:
            self.mapper.close()
        self._scene = None
        self._pose = None
        super().close()

    # --- episode setup ------------------------------------------------------------------------
    def _unbind_trace(self) -> None:
        """Detach the coverage tracker and the mapper from the trace (before its renderer closes)."""
        if self._trace is None:
            return
        if self._coverage is not None:
            self._coverage.bind_trace(None)
        if getattr(self.mapper, "trace", None) is self._trace:
            self.mapper.bind_trace(None)  # type: ignore[union-attr]
        self._trace = None

    def _setup_scene(self, scene: SemanticScene) -> None:
        """Per-scene state: ground truth, navigation grid, renderer, coverage rasters."""
        from gpocc_env.render import SceneRenderer  # lazy: pyrender / OpenGL

        cfg = self.config
        # The navigation grid and the voxel ground truth are independent numpy work of seconds on a
        # large scan (when neither cache holds them): build them side by side.
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="gpocc-nav") as pool:
            nav = pool.submit(navigation_grid, scene, cfg.agent)
            self._gt = scene_ground_truth(scene, cfg.voxel_size)
            self._nav = nav.result()
        self._scored_observed = RunningConfusion(self._gt.labels)
        self._scored_scene = RunningConfusion(self._gt.labels)
        self._unbind_trace()
        if self._renderer is not None:
            self._renderer.close()
        self._renderer = SceneRenderer(scene, cfg.camera)  # the rig is the renderer's config
        attach = getattr(self.mapper, "attach_ground_truth", None)
        if callable(attach):  # the oracle may take classes from the voxel ground truth
            attach(self._gt.grid, self._gt.labels)
        self._coverage = CoverageTracker(
            scene, self._gt.grid, cfg.coverage_cell_m, cfg.agent.height, cfg.raycast
        )
        grid = self._gt.grid
        self._band = z_band_slice(
            grid, scene.floor_z + cfg.agent.step_height, scene.floor_z + cfg.agent.height
        )
        self._trace = self._make_trace() if cfg.trace_backend == "gl" else None
        cell = cfg.observation.map_cell_m
        shape = tuple(int(s) for s in np.ceil(grid.extent[:2] / cell).astype(np.int64))
        self._trajectory = TrajectoryRaster(grid.origin[:2], shape, cell)  # type: ignore[arg-type]
        self._scene = scene
        logger.info(
            "scene %s: grid %s, %.1f m^2 navigable", scene.name, grid.shape, self._nav.navigable_area_m2
        )

    def _make_trace(self) -> GLVoxelTrace | None:
        """The GL voxel trace for coverage (and the oracle mapper when its settings allow), or None."""
        from gpocc_env.render.voxel_trace import TraceSpec

        cfg, gt, coverage = self.config, self._gt, self._coverage
        assert gt is not None and coverage is not None
        oracle = self.mapper if isinstance(self.mapper, OracleMapper) else None
        if oracle is not None and oracle.config.raycast != cfg.raycast:
            logger.info("oracle mapper traces with its own ray-cast config: it stays in numpy")
            oracle = None
        source = "none" if oracle is None else oracle.config.label_source
        spec = TraceSpec(
            gt.grid,
            cfg.raycast,
            column_band=self._band,
            label_source=source,
            ground_truth=gt.labels if source == "ground_truth" else None,
            **coverage.trace_floor(),  # type: ignore[arg-type]
        )
        trace = self._renderer.voxel_trace(spec)
        coverage.bind_trace(trace)
        if oracle is not None:
            oracle.bind_trace(trace)
        return trace

    def _start_pose(self, option: Any) -> AgentPose:
        nav = self._nav
        assert nav is not None and self._scene is not None
        if option is not None:
            return parse_start_pose(option, nav, self.config.motion, self._scene.name)
        xy = nav.sample_free_xy(self.np_random, self.config.start_clearance_m)
        yaw = float(self.np_random.uniform(-math.pi, math.pi))
        return AgentPose(float(xy[0]), float(xy[1]), wrap_angle(yaw), 0.0)

    # --- per step -----------------------------------------------------------------------------
    def _capture(self) -> list[Frame]:
        """Render every camera of the rig at the current pose."""
        cfg, pose, scene = self.config, self._pose, self._scene
        assert pose is not None and scene is not None
        trace = self._trace
        # The traced oracle reads the label attachment in place: no label read-back then.
        labels = getattr(self.mapper, "needs_labels", False) and not (
            trace is not None and getattr(self.mapper, "trace", None) is trace
        )
        modes = ("rgb", "depth", "labels") if labels else ("rgb", "depth")
        frames = []
        for i, offset in enumerate(cfg.camera.yaw_offsets_rad):
            cam_to_world = pose.camera_pose(scene.floor_z, cfg.agent.camera_height, offset)
            out = self._renderer.render(cam_to_world, modes=modes, trace=trace)
            intr = self._renderer.intrinsics
            frames.append(Frame(out.rgb, out.depth, intr, cam_to_world, out.labels, i, self._steps, trace))
        return frames

    def _perceive(self, frames: list[Frame]) -> None:
        self._coverage.update(frames)  # type: ignore[union-attr]
        if self.mapper is not None:
            self.mapper.update(frames)

    def _coverage_value(self, stats: CoverageStats) -> float:
        return stats.explored_m2 if self.config.reward.coverage_kind == "area" else stats.observed_m3

    def _scene_iou(self, pred: np.ndarray | None = None) -> float:
        """The mapper's binary IoU on the whole scene grid (``pred``: its labels, when already read)."""
        scored = self._scored_scene
        assert scored is not None
        scored.update(occupancy_labels(self.mapper) if pred is None else pred)  # type: ignore[arg-type]
        return scored.binary_iou()

    # --- outputs ------------------------------------------------------------------------------
    def _observation(self, stats: CoverageStats) -> dict[str, np.ndarray]:
        obs: dict[str, np.ndarray] = {}
        zfar = self.config.camera.zfar
        chw = self.config.observation.image_layout == "chw"
        if "rgb" in self.keys:
            for key, frame in zip(self._rgb_keys, self._frames, strict=True):
                obs[key] = np.ascontiguousarray(frame.rgb.transpose(2, 0, 1)) if chw else frame.rgb
        if "depth" in self.keys:
            for key, frame in zip(self._depth_keys, self._frames, strict=True):
                depth = np.clip(frame.depth, 0.0, zfar).astype(np.float32)
                obs[key] = depth[None] if chw else depth[:, :, None]
        if "pose" in self.keys:
            obs["pose"] = relative_pose(self._pose, self._start)  # type: ignore[arg-type]
        if "map" in self.keys:
            egomap = egocentric_map(  # [C, S, S]
                self.mapper,  # type: ignore[arg-type]
                self._gt.grid,  # type: ignore[union-attr]
                self._band,
                self._pose,  # type: ignore[arg-type]
                self._trajectory,  # type: ignore[arg-type]
                self._map_sampler,
                self.config.observation,
                self.config.agent.radius,
            )
            obs["map"] = egomap if chw else np.ascontiguousarray(egomap.transpose(1, 2, 0))
        if "occupancy" in self.keys:
            grid = local_grid_for_pose(
                self._frames[0].cam_to_world,
                self._scene.floor_z,  # type: ignore[union-attr]
                self.config.voxel_size,
                self.config.observation.occupancy_shape,
            )
            obs["occupancy"] = np.ascontiguousarray(occupancy_labels(self.mapper, grid), dtype=np.uint8)  # type: ignore[arg-type]
        if "coverage" in self.keys:
            obs["coverage"] = np.array([stats.explored_ratio], dtype=np.float32)
        return obs

    def _info(self, stats: CoverageStats, terms: dict[str, float], collided: bool) -> dict[str, Any]:
        info: dict[str, Any] = {
            "explored_area_m2": stats.explored_m2,
            "explored_ratio": stats.explored_ratio,
            "observed_volume_m3": stats.observed_m3,
            "collisions": self._collisions,
            "collided": collided,
            "reward_terms": dict(terms),
            "scene": self._scene.name,  # type: ignore[union-attr]
        }
        if self.config.info_metrics:
            info.update(self.metrics())
        return info

    def metrics(self) -> dict[str, float]:
        """The mapper's scene-level ``iou`` / ``miou`` on the observed voxels, and ``scene_iou`` on the whole grid."""
        if self.mapper is None or self._gt is None:
            raise RuntimeError("ExploreEnv.metrics: needs a mapper and a reset env")
        pred = occupancy_labels(self.mapper)
        scored = self._scored_observed
        assert scored is not None
        scored.update(pred, self._coverage.observed_mask())  # type: ignore[union-attr]
        m = scored.metrics
        return {"iou": float(m.iou()), "miou": float(m.miou()), "scene_iou": self._scene_iou(pred)}
