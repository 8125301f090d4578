"""``GPOcc/Drive-v0``: the paper's nuScenes setting as an env, surround views of procedural streets."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gpocc_env.core.classes import OUTDOOR_NUM_CLASSES
from gpocc_env.core.frame import Frame
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.core.limits import MAX_OUTDOOR_SCENE_EXTENT_M
from gpocc_env.envs.drive.collisions import CollisionChecker
from gpocc_env.envs.drive.config import DriveConfig
from gpocc_env.envs.drive.rig import NUSCENES_RIG, camera_poses
from gpocc_env.envs.drive.scenes import LoadedStreets, load_streets
from gpocc_env.envs.drive.vehicle import EgoState, bicycle_step, pure_pursuit
from gpocc_env.envs.drive.views import bev_from_labels, composite
from gpocc_env.mappers.base import MapperBase
from gpocc_env.mappers.registry import make_mapper
from gpocc_env.metrics.occupancy import OccupancyMetrics
from gpocc_env.render.renderer import SceneRenderer
from gpocc_env.scenes.streets.actors import TrafficState
from gpocc_env.scenes.streets.network import Polyline, wrap_angle

IMAGE_KEYS: tuple[str, ...] = tuple(f"rgb_{c.name[4:].lower()}" for c in NUSCENES_RIG)  # rgb_front, ...
ROUTE_START_M = 6.0  # the ego starts at least this far along its route (past the first intersection's centre)
ROUTE_START_SPREAD_M = 24.0  # ... and up to this much farther (uniform), along the first road segment
ROUTE_END_MARGIN_M = 3.0  # the route is complete this close to its end
_LANE_FOLLOW_ACCEL = (0.0, 1.0, -1.0)  # discrete actions: keep speed, accelerate, brake (x max accel / brake)


class DriveEnv(gym.Env):
    """Drive a route through procedural streets while a mapper builds semantic occupancy round the car.

    An ego vehicle (kinematic bicycle model) follows a route of ``route_segments`` road segments
    through a seeded street scene (:mod:`gpocc_env.scenes.streets`: roads with lanes and
    intersections, sidewalks, blocks of buildings, parks and lots, street furniture, parked and
    moving vehicles, pedestrians) and sees it through the nuScenes six-camera rig
    (:data:`~gpocc_env.envs.drive.rig.NUSCENES_RIG`), rendered headless. Each step the six frames go
    to a mapper as one synchronised batch; its occupancy on the ego-centred grid is scored against
    the ground truth with SurroundOcc's 16 nuScenes classes + empty (the paper's outdoor setting).

    ## Action space

    ``vehicle.mode="continuous"`` (``GPOcc/Drive-v0``): ``Box(-1, 1, (2,), float32)`` =
    (steering, throttle). Steering +1 turns left by ``max_steer_deg`` (35 deg); throttle > 0
    accelerates by up to ``max_accel`` (3 m/s^2), < 0 brakes by up to ``max_brake`` (6 m/s^2); no reverse.

    ``vehicle.mode="lane_follow"`` (``GPOcc/DriveLaneFollow-v0``): ``Discrete(3)``; a pure-pursuit
    controller steers along the route's lane:

    | index | action | effect |
    | --- | --- | --- |
    | 0 | ``keep`` | keep the speed |
    | 1 | ``accelerate`` | + ``max_accel`` |
    | 2 | ``brake`` | - ``max_brake`` |

    One step is ``dt`` = 0.5 s (nuScenes keyframes, 2 Hz), integrated in ``substeps`` (5).

    ## Observation space

    A ``Dict`` with the keys of ``observation_keys`` (default ``images, pose, speed, route, bev``;
    ``depths``, ``occupancy`` and ``occupancy_gt`` on request). ``C`` = 6 cameras in the order front,
    front-left, front-right, back, back-left, back-right; ``H x W`` = 96 x 176 by default;
    ``X x Y x Z`` = the ego grid (100 x 100 x 16 by default).

    | key | dtype, shape | units, frame |
    | --- | --- | --- |
    | ``rgb_front``, ``rgb_front_left``, ``rgb_front_right``, ``rgb_back``, ``rgb_back_left``, ``rgb_back_right`` | uint8 ``(H, W, 3)`` each | colour of each camera (the key ``images`` of ``observation_keys`` asks for all six) |
    | ``depths`` | float32 ``(C, H, W)`` | z-depth along each optical axis, metres, 0 = nothing within ``zfar`` (80 m) |
    | ``pose`` | float32 ``(3,)`` | ego x, y (m, world, z up) and heading (rad, CCW from world +x, [-pi, pi]) |
    | ``speed`` | float32 ``(1,)`` | m/s |
    | ``route`` | float32 ``(2K,)`` | the next ``route_points`` K (10) route waypoints every ``route_spacing`` (2 m) as x0, y0, x1, y1, ..., ego frame (x forward, y left), metres |
    | ``bev`` | uint8 ``(X, Y, 1)`` | the mapper's BEV semantic map: class of the highest occupied voxel per ego-grid column, 0 = empty (one channel, so that SB3 takes it for an image) |
    | ``occupancy`` | uint8 ``(X, Y, Z)`` | the mapper's class ids on the ego grid |
    | ``occupancy_gt`` | uint8 ``(X, Y, Z)`` | ground-truth class ids on the ego grid |

    The ego grid is yawed with the vehicle: axis 0 forward (index 0 at the back), axis 1 left
    (index 0 at the right), axis 2 up; 0.5 m voxels, centred on the vehicle, heights [-5, 3] m of
    the nuScenes LiDAR frame (1.84 m above the road). ``ego_grid="surroundocc"`` is the paper's
    200 x 200 x 16 grid over [-50, 50] x [-50, 50] x [-5, 3] m. Class ids:
    :class:`~gpocc_env.core.classes.OutdoorClassId`.

    ## Rewards

    The sum of ``info["reward_terms"]`` (``DriveRewardConfig``): ``progress`` (0.1 per metre along
    the route this step), ``occupancy`` (0.1 x the mapper's occupancy IoU on the ego grid this step,
    a fraction; 0 without a mapper), ``collision`` (-10 once, when the vehicle hits an obstacle or a
    moving actor or leaves the carriageway) and ``step`` (0 per step).

    ## Starting state

    ``reset(seed=...)``: a scene among the split's first ``scene_pool`` (or ``scene_index``), a route
    of ``route_segments`` road segments drawn as a walk over the intersections without U-turns, the
    ego on its lane 6-30 m along it (uniform), heading along the lane, at ``start_speed``
    (4 m/s); the traffic starts where the scene's seed put it. All randomness comes from
    ``self.np_random``. The traffic is scripted and deterministic: every actor moves along its path
    at its own speed and holds while the ego or another vehicle stands on its path within 8 m ahead
    (:class:`~gpocc_env.scenes.streets.actors.TrafficState`), so it queues behind the ego and never
    drives into it from behind; it does not yield at intersections otherwise.

    ## Episode end

    Terminated when the route is complete (``info["success"]``) or on a collision / leaving the
    carriageway (``info["collision"]`` names the cause); truncated after ``max_episode_steps``
    (200 through registration, 100 s).

    ## Info

    ``route_progress_m``, ``route_length_m``, ``route_completion`` (fraction), ``collision`` (None,
    ``"obstacle"``, ``"traffic"`` or ``"off_road"``), ``success``, ``reward_terms``, ``scene``, ``time_s``;
    with a mapper and ``info_metrics=True`` also ``iou`` and ``miou`` (fractions) of the mapper on the
    whole ego grid this step (SurroundOcc's protocol: every voxel of the grid is scored).

    ## Arguments

    ``gymnasium.make("GPOcc/Drive-v0", render_mode=None, **fields)``, ``fields`` being those of
    :class:`~gpocc_env.envs.drive.config.DriveConfig` (sub-configs as dicts: ``camera={"width": 88}``),
    or ``config=DriveConfig(...)``. Unknown fields are errors listing the valid ones.
    ``render_mode="rgb_array"``: :meth:`render` returns the six views (front-left, front, front-right
    over back-left, back, back-right) beside the mapper's and the ground truth's BEV maps.
    ``mapper="oracle"`` (rendered depth and labels of the step's views; ``mapper_kwargs={"memory":
    True}`` keeps the static classes of every step so far), ``"backprojection"`` (depth only; class
    by height), ``"gpocc"`` (the learned GPOcc++ of the shipped ``assets/checkpoints/gpocc_pp_drive.pt``,
    read at the first ``reset``; ``mapper_kwargs``: ``checkpoint``, ``device``, the fields of
    ``perception.drive.mapper.SurroundGPOccConfig``) or an object of the mapper protocol over the 17
    outdoor classes.
    ``record_frames=True`` renders depth and labels of every view whatever the mapper
    (:attr:`frames`; the data builder :mod:`perception.data.drive`).

    ## Version history

    - v0: initial release (continuous and lane-following control, nuScenes rig, oracle and depth
      back-projection mappers, progress / occupancy / collision rewards).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self, render_mode: str | None = None, config: DriveConfig | None = None, **kwargs: Any
    ) -> None:
        if config is not None and kwargs:
            raise ValueError("DriveEnv: pass either config or keyword arguments, not both")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"DriveEnv: render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.config = config if config is not None else DriveConfig.from_dict(kwargs)
        self.render_mode = render_mode
        cfg = self.config
        self.mapper: MapperBase | None = self._make_mapper()
        self._needs_labels = self.mapper is not None and self.mapper.needs_labels
        n, h, w = len(NUSCENES_RIG), cfg.camera.height, cfg.camera.width
        grid = cfg.ego_grid
        if cfg.vehicle.mode == "continuous":
            self.action_space: spaces.Space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        else:
            self.action_space = spaces.Discrete(len(_LANE_FOLLOW_ACCEL))
        far = MAX_OUTDOOR_SCENE_EXTENT_M
        reach = cfg.route_spacing * cfg.route_points + ROUTE_START_M
        obs: dict[str, spaces.Space] = {
            **{key: spaces.Box(0, 255, (h, w, 3), np.uint8) for key in IMAGE_KEYS},
            "depths": spaces.Box(0.0, cfg.camera.zfar, (n, h, w), np.float32),
            "pose": spaces.Box(
                np.array([-far, -far, -np.pi], np.float32), np.array([far, far, np.pi], np.float32)
            ),
            "speed": spaces.Box(0.0, cfg.vehicle.max_speed, (1,), np.float32),
            "route": spaces.Box(-reach, reach, (2 * cfg.route_points,), np.float32),
            "bev": spaces.Box(0, 255, (*grid.shape[:2], 1), np.uint8),
            "occupancy": spaces.Box(0, 255, grid.shape, np.uint8),
            "occupancy_gt": spaces.Box(0, 255, grid.shape, np.uint8),
        }
        keys = [k for key in cfg.observation_keys for k in (IMAGE_KEYS if key == "images" else (key,))]
        self.observation_space = spaces.Dict({k: obs[k] for k in keys})
        self._renderers: dict[float, SceneRenderer] = {}
        self._loaded: LoadedStreets | None = None
        self._route: Polyline | None = None
        self._ego: EgoState | None = None
        self._s = 0.0
        self._s0 = ROUTE_START_M  # arc length of the episode's start on its route
        self._t = 0.0
        self._step = 0
        self._frames: list[Frame] = []
        self._gt: np.ndarray | None = None
        self._pred: np.ndarray | None = None
        self._actor_poses = np.zeros((0, 3))
        self._traffic: TrafficState | None = None
        self._collisions: CollisionChecker | None = None

    # --- gym API ------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        if options:
            raise ValueError(f"DriveEnv.reset: options are not supported yet, got {sorted(options)}")
        cfg = self.config
        index = (
            cfg.scene_index if cfg.scene_index is not None else int(self.np_random.integers(cfg.scene_pool))
        )
        loaded = load_streets(cfg.split, index, cfg.streets)
        if self._loaded is None or loaded.streets.seed != self._loaded.streets.seed:
            self._close_renderers()
            self._loaded = loaded
            self._collisions = CollisionChecker(loaded.streets)
        self._t, self._step = 0.0, 0
        self._traffic = TrafficState(loaded.streets.traffic)
        self._route = self._pick_route(loaded)
        (x, y), heading = self._route.at(self._s0)
        self._ego = EgoState(float(x), float(y), float(heading), cfg.vehicle.start_speed)
        self._s = self._s0
        if self.mapper is not None:
            self.mapper.reset(loaded.grid)
        self._observe()
        return self._observation(), self._info({}, None)

    def step(self, action: Any) -> tuple[dict, float, bool, bool, dict]:
        if self._ego is None or self._route is None or self._loaded is None:
            raise RuntimeError("DriveEnv.step: call reset() first")
        cfg, veh = self.config, self.config.vehicle
        steer, accel = self._controls(action)
        dt = veh.dt / veh.substeps
        collision: str | None = None
        s_before = self._s
        # The traffic decides once per step (from the ego's pose at its start) and moves evenly
        # through the substeps, at which the collisions are checked.
        assert self._traffic is not None
        s_traffic = self._traffic.s.copy()
        self._traffic.advance(veh.dt, self._footprint())
        s_next = self._traffic.s
        for k in range(veh.substeps):
            self._ego = bicycle_step(self._ego, steer, accel, dt, veh.wheelbase, veh.max_speed)
            self._s, _ = self._route.project((self._ego.x, self._ego.y), self._s)
            f = (k + 1) / veh.substeps
            poses = self._traffic.poses(s_traffic + f * (s_next - s_traffic))
            assert self._collisions is not None
            collision = self._collisions.check(self._footprint(), poses)
            if collision is not None:
                self._traffic.s = s_traffic + f * (s_next - s_traffic)
                break
        self._t += veh.dt
        self._step += 1
        self._observe()
        progress = max(self._s - s_before, 0.0)
        terms = {
            "progress": cfg.reward.progress * progress,
            "occupancy": 0.0,
            "collision": cfg.reward.collision if collision is not None else 0.0,
            "step": cfg.reward.step,
        }
        metrics = (
            self._metrics()
            if (self.mapper is not None and (cfg.info_metrics or cfg.reward.occupancy))
            else {}
        )
        if self.mapper is not None and cfg.reward.occupancy:
            terms["occupancy"] = cfg.reward.occupancy * _finite(metrics["iou"])
        success = self._s >= self._route.length - ROUTE_END_MARGIN_M
        terminated = collision is not None or success
        info = self._info(terms, collision)
        info["success"] = bool(success and collision is None)
        if cfg.info_metrics:
            info.update(metrics)
        return self._observation(), float(sum(terms.values())), bool(terminated), False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("DriveEnv.render: render_mode is None; make the env with render_mode='rgb_array'")
            return None
        if not self._frames:
            raise RuntimeError("DriveEnv.render: call reset() first")
        maps = ([self.bev()] if self.mapper is not None else []) + [bev_from_labels(self.ground_truth())]
        return composite(self._frames, maps)

    def close(self) -> None:
        self._close_renderers()
        if self.mapper is not None:
            self.mapper.close()
        super().close()

    # --- public helpers -----------------------------------------------------------------------
    @property
    def frames(self) -> list[Frame]:
        """The six frames of the latest step (front, front-left, front-right, back, back-left, back-right)."""
        return list(self._frames)

    def ego_grid(self) -> VoxelGridSpec:
        """The ego-centred grid of the current pose (world placement of the ``occupancy`` observations)."""
        if self._ego is None:
            raise RuntimeError("DriveEnv.ego_grid: call reset() first")
        return self.config.ego_grid.spec(self._ego.x, self._ego.y, self._ego.yaw)

    def ground_truth(self) -> np.ndarray:
        """``[X, Y, Z]`` uint8 ground truth on the current ego grid (static scene + moving actors)."""
        if self._gt is None:
            raise RuntimeError("DriveEnv.ground_truth: call reset() first")
        return self._gt

    def prediction(self) -> np.ndarray:
        """``[X, Y, Z]`` uint8 mapper labels on the current ego grid."""
        if self.mapper is None:
            raise RuntimeError("DriveEnv.prediction: the env has no mapper")
        if self._pred is None:
            self._pred = np.asarray(self.mapper.labels(self.ego_grid()), dtype=np.uint8)
        return self._pred

    def bev(self) -> np.ndarray:
        """``[X, Y]`` uint8 BEV semantic map of the mapper on the current ego grid."""
        return bev_from_labels(self.prediction())

    def expert_action(self, gap_m: float = 12.0) -> int:
        """A ``lane_follow`` action that keeps a gap: brake when an actor is ahead in the lane, else cruise at 8 m/s."""
        if self._ego is None or self._route is None:
            raise RuntimeError("DriveEnv.expert_action: call reset() first")
        ahead, _ = self._route.at(self._s + np.arange(2.0, gap_m, 1.0))
        poses = self._actor_poses
        if len(poses):
            d = np.linalg.norm(ahead[:, None, :] - poses[None, :, :2], axis=-1)
            if (d < 2.5).any():
                return 2
        return 1 if self._ego.speed < 8.0 else 0

    # --- internals ----------------------------------------------------------------------------
    def _make_mapper(self) -> MapperBase | None:
        spec, kwargs = self.config.mapper, dict(self.config.mapper_kwargs)
        if spec is None and kwargs:
            raise ValueError("DriveEnv: mapper_kwargs need a mapper")
        if spec is not None and not isinstance(spec, str) and kwargs:
            raise ValueError("DriveEnv: mapper_kwargs need a mapper name, not an instance")
        try:
            return make_mapper(spec, family="street", **kwargs)
        except ValueError as exc:
            raise ValueError(f"DriveEnv: {exc}") from exc

    def _pick_route(self, loaded: LoadedStreets) -> Polyline:
        """A route whose start is clear of the traffic at t = 0 (at most 20 draws, then the last one)."""
        net = loaded.streets.network
        poses = loaded.streets.traffic.poses(0.0)
        route = None
        for _ in range(20):
            route = net.lane_path(net.random_walk(self.np_random, self.config.route_segments))
            self._s0 = ROUTE_START_M + float(self.np_random.uniform(0.0, ROUTE_START_SPREAD_M))
            (x, y), _ = route.at(self._s0)
            if len(poses) == 0 or np.min(np.hypot(poses[:, 0] - x, poses[:, 1] - y)) > 15.0:
                break
        assert route is not None
        return route

    def _controls(self, action: Any) -> tuple[float, float]:
        veh = self.config.vehicle
        if veh.mode == "continuous":
            a = np.asarray(action, dtype=np.float64).reshape(-1)
            if a.shape != (2,) or not np.all(np.isfinite(a)):
                raise ValueError(
                    f"DriveEnv.step: action must be 2 finite values (steering, throttle), got {action!r}"
                )
            a = np.clip(a, -1.0, 1.0)
            steer = float(a[0]) * math.radians(veh.max_steer_deg)
            accel = float(a[1]) * (veh.max_accel if a[1] >= 0 else veh.max_brake)
            return steer, accel
        if not self.action_space.contains(action) and not (np.isscalar(action) and int(action) in (0, 1, 2)):
            raise ValueError(
                f"DriveEnv.step: action must be 0, 1 or 2 (keep, accelerate, brake), got {action!r}"
            )
        k = int(action)
        accel = _LANE_FOLLOW_ACCEL[k] * (veh.max_accel if k == 1 else veh.max_brake)
        assert self._ego is not None and self._route is not None
        steer = pure_pursuit(self._ego, self._route, self._s, veh.lookahead, veh.wheelbase)
        limit = math.radians(veh.max_steer_deg)
        return float(np.clip(steer, -limit, limit)), accel

    def _footprint(self) -> np.ndarray:
        """``[5]`` the ego's footprint rectangle (centre, half sizes, yaw); the state is the rear axle."""
        veh, ego = self.config.vehicle, self._ego
        assert ego is not None
        c = veh.wheelbase / 2
        return np.array(
            [
                ego.x + c * math.cos(ego.yaw),
                ego.y + c * math.sin(ego.yaw),
                veh.length / 2,
                veh.width / 2,
                ego.yaw,
            ]
        )

    def _renderer(self, hfov: float) -> SceneRenderer:
        if hfov not in self._renderers:
            assert self._loaded is not None
            render = dataclasses.replace(self.config.camera, hfov_deg=hfov)  # the rig camera's field of view
            self._renderers[hfov] = SceneRenderer(self._loaded.streets.scene, render)
        return self._renderers[hfov]

    def _close_renderers(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers = {}

    def _observe(self) -> None:
        """Move the traffic to the current time, draw the six views, update the mapper and the ground truth."""
        assert self._loaded is not None and self._ego is not None
        traffic = self._loaded.streets.traffic
        self._actor_poses = self._traffic.poses()
        soup = traffic.soup(self._actor_poses)
        for hfov in sorted({c.hfov_deg for c in NUSCENES_RIG}):
            self._renderer(hfov).set_dynamic_geometry(*soup)
        modes = ["rgb"]
        record = self.config.record_frames
        if self.mapper is not None or "depths" in self.config.observation_keys or record:
            modes.append("depth")
        if self._needs_labels or record:
            modes.append("labels")
        frames = []
        for k, (cam, pose) in enumerate(
            zip(NUSCENES_RIG, camera_poses(self._ego.x, self._ego.y, self._ego.yaw), strict=True)
        ):
            r = self._renderer(cam.hfov_deg)
            out = r.render(pose, modes=modes)
            depth = (
                out.depth
                if out.depth is not None
                else np.zeros((r.intrinsics.height, r.intrinsics.width), np.float32)
            )
            frames.append(Frame(out.rgb, depth, r.intrinsics, pose, out.labels, k, self._step))  # type: ignore[arg-type]
        self._frames = frames
        if self.mapper is not None:
            self.mapper.update(frames)
        self._pred = None
        templates = traffic.templates()
        self._gt = self._loaded.ground_truth.labels(self.ego_grid(), templates, self._actor_poses)

    def _metrics(self) -> dict[str, float]:
        m = OccupancyMetrics(num_classes=OUTDOOR_NUM_CLASSES)
        pred, gt = self.prediction(), self.ground_truth()
        # Voxels empty in both count for no IoU (binary or per class): score the others only.
        m.update(pred, gt, mask=(pred > 0) | (gt > 0))
        return {"iou": float(m.iou()), "miou": float(m.miou())}

    def _observation(self) -> dict[str, np.ndarray]:
        assert self._ego is not None and self._route is not None
        keys = self.config.observation_keys
        out: dict[str, np.ndarray] = {}
        if "images" in keys:
            for key, frame in zip(IMAGE_KEYS, self._frames, strict=True):
                out[key] = frame.rgb
        if "depths" in keys:
            out["depths"] = np.stack([f.depth for f in self._frames]).astype(np.float32)
        if "pose" in keys:
            out["pose"] = np.array([self._ego.x, self._ego.y, wrap_angle(self._ego.yaw)], dtype=np.float32)
        if "speed" in keys:
            out["speed"] = np.array([self._ego.speed], dtype=np.float32)
        if "route" in keys:
            cfg = self.config
            pts, _ = self._route.at(self._s + cfg.route_spacing * np.arange(1, cfg.route_points + 1))
            c, s = math.cos(self._ego.yaw), math.sin(self._ego.yaw)
            d = pts - (self._ego.x, self._ego.y)
            local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1).reshape(-1)
            reach = cfg.route_spacing * cfg.route_points + ROUTE_START_M
            out["route"] = np.clip(local, -reach, reach).astype(np.float32)
        if "bev" in keys:
            out["bev"] = self.bev()[..., None]
        if "occupancy" in keys:
            out["occupancy"] = self.prediction().copy()
        if "occupancy_gt" in keys:
            out["occupancy_gt"] = self.ground_truth().copy()
        return out

    def _info(self, terms: dict[str, float], collision: str | None) -> dict[str, Any]:
        assert self._route is not None and self._loaded is not None
        return {
            "route_progress_m": float(self._s - self._s0),
            "route_length_m": float(self._route.length - self._s0),
            "route_completion": float(
                np.clip(
                    (self._s - self._s0) / max(self._route.length - self._s0 - ROUTE_END_MARGIN_M, 1e-6),
                    0.0,
                    1.0,
                )
            ),
            "collision": collision,
            "success": False,
            "reward_terms": dict(terms),
            "scene": self._loaded.streets.name,
            "time_s": float(self._t),
        }


def _finite(x: float) -> float:
    return x if math.isfinite(x) else 0.0
