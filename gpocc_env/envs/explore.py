"""``GPOcc/Explore-v0``: embodied exploration that scores occupancy perception."""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from typing import Any, ClassVar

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
from gpocc_env.core.frame import Frame
from gpocc_env.core.grid import local_grid_for_pose
from gpocc_env.envs.config import ExploreConfig
from gpocc_env.envs.coverage import CoverageStats, CoverageTracker
from gpocc_env.envs.episode import Episode, SceneState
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
from gpocc_env.envs.scene_source import SceneGroundTruth, SceneSource, scene_ground_truth
from gpocc_env.envs.tasks import StepOutcome, make_task
from gpocc_env.envs.topdown import z_band_slice
from gpocc_env.mappers.base import MapperBase
from gpocc_env.mappers.registry import make_mapper
from gpocc_env.metrics.running import RunningConfusion
from gpocc_env.scenes.scene import SemanticScene
from gpocc_env.voxels.trace import NumpyVoxelTrace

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

    With the default task (``"explore"``, :class:`~gpocc_env.envs.tasks.ExploreTask`), weighted terms (``RewardConfig``), each reported in ``info["reward_terms"]``; the reward is their sum:
    ``coverage`` (0.02 per m^2 of newly explored floor, Active Neural SLAM; or per m^3 of observed volume),
    ``occupancy`` (increase of the mapper's scene-level IoU over the whole ground-truth grid; off by default;
    privileged: it reads the ground truth, a training signal only),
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

    With the default task (``"explore"``): terminated on ``stop`` (when enabled) or when the explored
    ratio reaches ``coverage_target``; truncated after ``max_episode_steps`` (500 through registration).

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
    Each frame is traced once, for coverage and the oracle's map together (:mod:`gpocc_env.voxels.trace`):
    ``trace_backend="gl"`` (default) in a compute shader right after drawing it; ``"numpy"`` by the
    reference tracer, the same map up to float rounding. ``task=`` picks the reward and termination
    (:mod:`gpocc_env.envs.tasks`; ``GPOcc/ExploreCoverageTarget-v0`` is ``task="coverage_target"``).

    ## Version history

    - v0: initial release (discrete / continuous motion, oracle mapper, coverage and occupancy rewards);
      before its first tagged release the oracle's per-voxel class changed from "latest hit" to the
      voxelizer's priority rule, and frames are traced on the GL side by default; ``depth`` left the
      default keys (float32 metres is no image for SB3's checker and policies; ask for it by name);
      with ``mapper="gpocc"`` the scores of every step come from the running occupancy field;
      ``scene_options`` (and the reset option of that name) carry the scene loader's options, and a
      scene file that cannot be loaded raises ``SceneLoadError`` (missing, unreadable, unlabelled,
      implausible) instead of a plain ``ValueError``; reward and termination are a task object
      (``task=``, ``task_kwargs=``; the default ``"explore"`` unchanged), with
      ``GPOcc/ExploreCoverageTarget-v0`` for ``task="coverage_target"``.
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
        self.mapper: MapperBase | None = make_mapper(cfg.mapper, **dict(cfg.mapper_kwargs or {}))
        self.task = make_task(cfg.task, cfg, cfg.task_kwargs)
        if (self.task.needs_scene_iou or self.task.needs_embodied_iou) and self.mapper is None:
            raise ValueError(
                f"ExploreEnv: task {type(self.task).__name__} scores the mapper, but mapper=None"
            )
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
        self._composite = CompositeRenderer()
        # Built at reset, in the process that steps the env (vector-env workers): the scene's state
        # when a reset brings a new scene, the episode's at every reset (gpocc_env/envs/episode.py).
        self._world: SceneState | None = None
        self._episode: Episode | None = None

    # --- properties ---------------------------------------------------------------------------
    @property
    def scene(self) -> SemanticScene | None:
        """The current episode's scene (None before the first reset)."""
        return self._world.scene if self._world is not None else None

    @property
    def agent_pose(self) -> AgentPose | None:
        return self._episode.pose if self._episode is not None else None

    @property
    def navigation(self) -> NavigationGrid | None:
        return self._world.navigation if self._world is not None else None

    @property
    def ground_truth(self) -> SceneGroundTruth | None:
        return self._world.ground_truth if self._world is not None else None

    @property
    def episode(self) -> Episode | None:
        """The current episode's state (None before the first reset and after :meth:`close`)."""
        return self._episode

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
        if self._world is None or scene is not self._world.scene:
            self._release_world()
            self._world = self._setup_scene(scene)
        world = self._world
        pose = self._start_pose(world, options.get("start_pose"))
        cell = self.config.observation.map_cell_m
        grid = world.ground_truth.grid
        shape = tuple(int(s) for s in np.ceil(grid.extent[:2] / cell).astype(np.int64))
        trajectory = TrajectoryRaster(grid.origin[:2], (shape[0], shape[1]), cell)
        trajectory.reset(pose.xy)
        world.trace.reset()
        world.scored_observed.reset()
        world.scored_scene.reset()
        if self.mapper is not None:
            self.mapper.reset(grid)
        ep = self._episode = Episode(world, start=pose, pose=pose, trajectory=trajectory)
        ep.frames = self._capture(ep)
        self._perceive(ep)
        stats = world.coverage.stats(world.trace)
        iou, embodied = self._task_scores(world)
        self.task.reset(StepOutcome(stats, iou, embodied_iou=embodied))
        return self._observation(ep, stats), self._info(ep, stats, {}, collided=False)

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        ep = self._episode
        if ep is None:
            raise RuntimeError("ExploreEnv.step: call reset() first")
        world = ep.world
        command = parse_action(action, self.action_space, self._actions, self.config.motion)
        collided = False
        if not command.stop:
            result = apply_motion(ep.pose, command, world.navigation, self.config.motion)
            collided = result.collided
            ep.pose = result.pose
            ep.collisions += int(collided)
            ep.trajectory.add(ep.pose.xy)
            ep.frames = self._capture(ep)
            self._perceive(ep)
        ep.steps += 1
        stats = world.coverage.stats(world.trace)
        iou, embodied = self._task_scores(world)
        outcome = StepOutcome(stats, iou, collided, command.stop, ep.steps, embodied_iou=embodied)
        terms, terminated = self.task.step(outcome)
        reward = float(sum(terms.values()))
        return self._observation(ep, stats), reward, terminated, False, self._info(ep, stats, terms, collided)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn(
                "ExploreEnv.render: render_mode is None; make the env with render_mode='rgb_array'"
            )
            return None
        ep = self._episode
        if ep is None:
            raise RuntimeError("ExploreEnv.render: call reset() first")
        pred = obs = None
        if self.mapper is not None:
            pred, obs = self.mapper.labels(), self.mapper.observed()
        gt = ep.world.ground_truth
        return self._composite.draw(
            ep.frames[0].rgb, gt.grid, gt.labels, pred, obs, ep.trajectory.points, ep.pose
        )

    def close(self) -> None:
        self._release_world()
        if self.mapper is not None:
            self.mapper.close()
        self._world = None
        self._episode = None
        super().close()

    # --- scene setup --------------------------------------------------------------------------
    def _setup_scene(self, scene: SemanticScene) -> SceneState:
        """Per-scene state: ground truth, navigation grid, renderer, coverage raster, the frame trace."""
        from gpocc_env.render import SceneRenderer  # lazy: pyrender / OpenGL

        cfg = self.config
        # The navigation grid and the voxel ground truth are independent numpy work of seconds on a
        # large scan (when neither cache holds them): build them side by side.
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="gpocc-nav") as pool:
            nav_job = pool.submit(navigation_grid, scene, cfg.agent)
            gt = scene_ground_truth(scene, cfg.voxel_size)
            nav = nav_job.result()
        renderer = SceneRenderer(scene, cfg.camera)  # the rig is the renderer's config
        coverage = CoverageTracker(scene, gt.grid, cfg.coverage_cell_m, cfg.agent.height)
        band = z_band_slice(gt.grid, scene.floor_z + cfg.agent.step_height, scene.floor_z + cfg.agent.height)
        # One trace per frame for coverage and, when it traces with the env's settings, the mapper.
        source = None
        if self.mapper is not None:
            self.mapper.attach_ground_truth(gt.grid, gt.labels)
            source = self.mapper.shared_trace_labels(cfg.raycast)
        spec = coverage.trace_spec(
            cfg.raycast, band, source or "none", gt.labels if source == "ground_truth" else None
        )
        gl = renderer.voxel_trace(spec) if cfg.trace_backend == "gl" else None
        trace = gl if gl is not None else NumpyVoxelTrace(spec)
        if self.mapper is not None:
            self.mapper.use_trace(trace if source is not None else None)
        logger.info("scene %s: grid %s, %.1f m^2 navigable", scene.name, gt.grid.shape, nav.navigable_area_m2)
        return SceneState(
            scene,
            gt,
            nav,
            renderer,
            coverage,
            trace,
            mapper_shares_trace=source is not None,
            band=band,
            scored_observed=RunningConfusion(gt.labels),
            scored_scene=RunningConfusion(gt.labels),
        )

    def _release_world(self) -> None:
        """Take the trace back from the mapper and close the scene's renderer (which frees the GL trace)."""
        if self._world is None:
            return
        if self.mapper is not None:
            self.mapper.use_trace(None)
        self._world.renderer.close()

    def _start_pose(self, world: SceneState, option: Any) -> AgentPose:
        nav = world.navigation
        if option is not None:
            return parse_start_pose(option, nav, self.config.motion, world.scene.name)
        xy = nav.sample_free_xy(self.np_random, self.config.start_clearance_m)
        yaw = float(self.np_random.uniform(-math.pi, math.pi))
        return AgentPose(float(xy[0]), float(xy[1]), wrap_angle(yaw), 0.0)

    # --- per step -----------------------------------------------------------------------------
    def _capture(self, ep: Episode) -> list[Frame]:
        """Render every camera of the rig at the current pose (traced on the GL side as drawn, if GL)."""
        cfg, world = self.config, ep.world
        # A mapper that shares the trace reads the labels there (on the GL side: in place).
        labels = world.trace.needs_label_images or (
            self.mapper is not None and self.mapper.needs_labels and not world.mapper_shares_trace
        )
        modes = ("rgb", "depth", "labels") if labels else ("rgb", "depth")
        draw_trace, intr = world.trace.draw_trace, world.renderer.intrinsics
        frames = []
        for i, offset in enumerate(cfg.camera.yaw_offsets_rad):
            cam_to_world = ep.pose.camera_pose(world.scene.floor_z, cfg.agent.camera_height, offset)
            out = world.renderer.render(cam_to_world, modes=modes, trace=draw_trace)
            frames.append(Frame(out.rgb, out.depth, intr, cam_to_world, out.labels, i, ep.steps))
        return frames

    def _perceive(self, ep: Episode) -> None:
        """Trace the step's frames once (coverage, and the mapper's map when shared), then update the mapper."""
        ep.world.trace.record_captured(ep.frames)
        if self.mapper is not None:
            self.mapper.update(ep.frames)

    def _require_mapper(self, what: str) -> MapperBase:
        if self.mapper is None:
            raise RuntimeError(f"ExploreEnv.{what}: needs a mapper (mapper=None)")
        return self.mapper

    def _task_scores(self, world: SceneState) -> tuple[float | None, float | None]:
        """The scene IoU and the IoU on the observed voxels, each only when the task needs it."""
        need_scene, need_embodied = self.task.needs_scene_iou, self.task.needs_embodied_iou
        if not (need_scene or need_embodied):
            return None, None
        pred = self._require_mapper("task scores").labels()  # read once for both
        embodied = None
        if need_embodied:
            world.scored_observed.update(pred, world.trace.observed())
            embodied = world.scored_observed.binary_iou()
        return (self._scene_iou(world, pred) if need_scene else None), embodied

    def _scene_iou(self, world: SceneState, pred: np.ndarray | None = None) -> float:
        """The mapper's binary IoU on the whole scene grid (``pred``: its labels, when already read)."""
        labels = self._require_mapper("scene_iou").labels() if pred is None else pred
        world.scored_scene.update(labels)
        return world.scored_scene.binary_iou()

    # --- outputs ------------------------------------------------------------------------------
    def _observation(self, ep: Episode, stats: CoverageStats) -> dict[str, np.ndarray]:
        obs: dict[str, np.ndarray] = {}
        cfg, world = self.config, ep.world
        zfar = cfg.camera.zfar
        chw = cfg.observation.image_layout == "chw"
        if "rgb" in self.keys:
            for key, frame in zip(self._rgb_keys, ep.frames, strict=True):
                obs[key] = np.ascontiguousarray(frame.rgb.transpose(2, 0, 1)) if chw else frame.rgb
        if "depth" in self.keys:
            for key, frame in zip(self._depth_keys, ep.frames, strict=True):
                depth = np.clip(frame.depth, 0.0, zfar).astype(np.float32)
                obs[key] = depth[None] if chw else depth[:, :, None]
        if "pose" in self.keys:
            obs["pose"] = relative_pose(ep.pose, ep.start)
        if "map" in self.keys:
            egomap = egocentric_map(  # [C, S, S]
                self._require_mapper("map"),
                world.ground_truth.grid,
                world.band,
                ep.pose,
                ep.trajectory,
                self._map_sampler,
                cfg.observation,
                cfg.agent.radius,
            )
            obs["map"] = egomap if chw else np.ascontiguousarray(egomap.transpose(1, 2, 0))
        if "occupancy" in self.keys:
            grid = local_grid_for_pose(
                ep.frames[0].cam_to_world,
                world.scene.floor_z,
                cfg.voxel_size,
                cfg.observation.occupancy_shape,
            )
            labels = self._require_mapper("occupancy").labels(grid)
            obs["occupancy"] = np.ascontiguousarray(labels, dtype=np.uint8)
        if "coverage" in self.keys:
            obs["coverage"] = np.array([stats.explored_ratio], dtype=np.float32)
        return obs

    def _info(
        self, ep: Episode, stats: CoverageStats, terms: dict[str, float], collided: bool
    ) -> dict[str, Any]:
        info: dict[str, Any] = {
            "explored_area_m2": stats.explored_m2,
            "explored_ratio": stats.explored_ratio,
            "observed_volume_m3": stats.observed_m3,
            "collisions": ep.collisions,
            "collided": collided,
            "reward_terms": dict(terms),
            "scene": ep.world.scene.name,
        }
        if self.config.info_metrics:
            info.update(self.metrics())
        return info

    def metrics(self) -> dict[str, float]:
        """The mapper's scene-level ``iou`` / ``miou`` on the observed voxels, and ``scene_iou`` on the whole grid."""
        if self.mapper is None or self._world is None:
            raise RuntimeError("ExploreEnv.metrics: needs a mapper and a reset env")
        world = self._world
        pred = self.mapper.labels()
        world.scored_observed.update(pred, world.trace.observed())
        m = world.scored_observed.metrics
        return {"iou": float(m.iou()), "miou": float(m.miou()), "scene_iou": self._scene_iou(world, pred)}
