"""Observation space and observations of the exploration env (a ``Dict``; the user picks the keys).

| key | space | meaning |
| --- | --- | --- |
| ``rgb`` (``rgb_i``) | uint8 ``[H, W, 3]`` | colour image of camera i |
| ``depth`` (``depth_i``) | float32 ``[H, W, 1]`` | z-depth, metres, 0 = nothing within zfar |
| ``pose`` | float32 ``[4]`` | ``(x, y)`` metres in the episode-start frame (x ahead, y left), yaw (rad, CCW, [-pi, pi)) relative to the start, pitch (rad, > 0 up) |
| ``map`` | uint8 ``[S, S, C]`` | egocentric top-down map of the mapper: agent at the centre, heading up; 0 / 255 |

With ``image_layout="chw"`` the rgb, depth and map arrays are channel-first (``[3, H, W]``, ``[1, H, W]``,
``[C, S, S]``).
| ``occupancy`` | uint8 ``[X, Y, Z]`` | mapper class ids on the local grid of camera 0 (x ahead, y left, z up) |
| ``coverage`` | float32 ``[1]`` | explored floor ratio, 0..1 |
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from gpocc_env.agent.motion import AgentPose, wrap_angle
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.core.limits import check_raster_cells
from gpocc_env.envs.config import CameraConfig, ObservationConfig
from gpocc_env.envs.topdown import obstacle_and_explored
from gpocc_env.mappers.base import MapperBase

POSE_LIMIT_M = 1000.0


def image_keys(camera: CameraConfig) -> tuple[list[str], list[str]]:
    """``(rgb keys, depth keys)``: ``rgb`` / ``depth`` for one camera, ``rgb_i`` / ``depth_i`` for a rig."""
    if camera.num_cameras == 1:
        return ["rgb"], ["depth"]
    n = camera.num_cameras
    return [f"rgb_{i}" for i in range(n)], [f"depth_{i}" for i in range(n)]


def build_observation_space(
    keys: tuple[str, ...], camera: CameraConfig, obs: ObservationConfig
) -> spaces.Dict:
    """The ``Dict`` space of the chosen keys (sizes from the configs)."""
    out: dict[str, spaces.Space] = {}
    h, w = camera.height, camera.width
    rgb_keys, depth_keys = image_keys(camera)
    chw = obs.image_layout == "chw"
    if "rgb" in keys:
        for k in rgb_keys:
            out[k] = spaces.Box(0, 255, (3, h, w) if chw else (h, w, 3), np.uint8)
    if "depth" in keys:
        for k in depth_keys:
            out[k] = spaces.Box(0.0, float(camera.zfar), (1, h, w) if chw else (h, w, 1), np.float32)
    if "pose" in keys:
        lim = np.array([POSE_LIMIT_M, POSE_LIMIT_M, math.pi, math.pi / 2], dtype=np.float32)
        out["pose"] = spaces.Box(-lim, lim, (4,), np.float32)
    if "map" in keys:
        c, size = len(obs.map_channels), obs.map_size
        out["map"] = spaces.Box(0, 255, (c, size, size) if chw else (size, size, c), np.uint8)
    if "occupancy" in keys:
        out["occupancy"] = spaces.Box(0, 255, obs.occupancy_shape, np.uint8)
    if "coverage" in keys:
        out["coverage"] = spaces.Box(0.0, 1.0, (1,), np.float32)
    return spaces.Dict(out)


def relative_pose(pose: AgentPose, start: AgentPose) -> np.ndarray:
    """``[4]`` float32 pose in the episode-start frame (see the module table)."""
    d = pose.xy - start.xy
    c, s = math.cos(start.yaw), math.sin(start.yaw)
    ahead, left = c * d[0] + s * d[1], -s * d[0] + c * d[1]
    lim = POSE_LIMIT_M
    return np.array(
        [np.clip(ahead, -lim, lim), np.clip(left, -lim, lim), wrap_angle(pose.yaw - start.yaw), pose.pitch],
        dtype=np.float32,
    )


class EgocentricMapSampler:
    """Samples allocentric 2D rasters into the egocentric map window (nearest cell).

    Map cell ``(row, col)`` lies ``(S/2 - row - 0.5) * cell`` ahead of the agent and
    ``(S/2 - col - 0.5) * cell`` to its left: row 0 is the far front, column 0 the far left.
    """

    def __init__(self, size: int, cell_m: float) -> None:
        offs = (size / 2.0 - np.arange(size) - 0.5) * cell_m
        ahead, left = np.meshgrid(offs, offs, indexing="ij")  # [S, S] (row, col)
        self.ahead, self.left = ahead.ravel(), left.ravel()
        self.size = size

    def world_points(self, pose: AgentPose) -> np.ndarray:
        """``[S*S, 2]`` world xy of the map cells."""
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        x = pose.x + c * self.ahead - s * self.left
        y = pose.y + s * self.ahead + c * self.left
        return np.stack([x, y], axis=-1)

    def sample(
        self,
        rasters: list[np.ndarray],  # each [NX, NY] bool, allocentric
        origin: np.ndarray,  # [2] world xy of the rasters' minimum corner
        cell: float,
        pose: AgentPose,
    ) -> np.ndarray:
        """``[C, S, S]`` uint8, 255 where the raster is set, 0 elsewhere or outside."""
        ij = np.floor((self.world_points(pose) - origin) * (1.0 / cell)).astype(np.int64)
        out = np.zeros((len(rasters), self.size * self.size), dtype=np.uint8)
        shapes = {r.shape for r in rasters}
        if len(shapes) != 1:
            raise ValueError(f"EgocentricMapSampler.sample: rasters of different shapes {sorted(shapes)}")
        nx, ny = shapes.pop()
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)
        flat = ij[ok, 0] * ny + ij[ok, 1]  # one gather index for every raster
        for c, r in enumerate(rasters):
            out[c, ok] = (r.reshape(-1)[flat] != 0).view(np.uint8) * np.uint8(255)
        return out.reshape(len(rasters), self.size, self.size)


class TrajectoryRaster:
    """The cells the agent's centre has passed through, on a 2D allocentric raster."""

    def __init__(self, origin: np.ndarray, shape: tuple[int, int], cell: float) -> None:
        check_raster_cells(shape, cell, "TrajectoryRaster: the trajectory raster", "observation.map_cell_m")
        self.origin, self.cell = np.asarray(origin, dtype=np.float64), float(cell)
        self.mask = np.zeros(shape, dtype=bool)
        self.points: list[np.ndarray] = []

    def reset(self, xy: np.ndarray) -> None:
        self.mask[:] = False
        self.points = []
        self.add(xy)

    def add(self, xy: np.ndarray) -> None:
        """Mark the segment from the previous position to ``xy`` (world, metres)."""
        xy = np.asarray(xy, dtype=np.float64)
        prev = self.points[-1] if self.points else xy
        n = max(2, math.ceil(float(np.linalg.norm(xy - prev)) / (0.5 * self.cell)) + 1)
        seg = prev + np.linspace(0.0, 1.0, n)[:, None] * (xy - prev)
        ij = np.floor((seg - self.origin) / self.cell).astype(np.int64)
        nx, ny = self.mask.shape
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)
        self.mask[ij[ok, 0], ij[ok, 1]] = True
        self.points.append(xy)


def egocentric_map(
    mapper: MapperBase,
    grid: VoxelGridSpec,
    band: slice,
    pose: AgentPose,
    trajectory: TrajectoryRaster,
    sampler: EgocentricMapSampler,
    obs: ObservationConfig,
    agent_radius: float,
) -> np.ndarray:
    """``[C, S, S]`` uint8 ``map`` observation (channels in ``obs.map_channels`` order).

    Only the scene-grid columns within the window's reach (half its diagonal) are projected, so the
    cost does not grow with the scene.
    """
    channels = obs.map_channels
    out = np.zeros((len(channels), obs.map_size, obs.map_size), np.uint8)
    vox = [c for c in channels if c in ("occupied", "explored")]
    if vox:
        reach = obs.map_size * obs.map_cell_m * math.sqrt(0.5) + grid.voxel_size
        shape2 = np.asarray(grid.shape[:2])
        lo = np.clip(np.floor((pose.xy - reach - grid.origin[:2]) / grid.voxel_size).astype(int), 0, shape2)
        hi = np.clip(np.ceil((pose.xy + reach - grid.origin[:2]) / grid.voxel_size).astype(int), 0, shape2)
        window = (slice(lo[0], max(hi[0], lo[0] + 1)), slice(lo[1], max(hi[1], lo[1] + 1)))
        columns = mapper.columns(band)  # (occupied, observed) [X, Y] on the scene grid, or None
        if columns is not None:
            occupied = columns[0][window]
            explored = columns[1][window] & ~occupied
        else:
            occupied, explored = obstacle_and_explored(
                mapper.labels()[window], mapper.observed()[window], band
            )
        rasters = {"occupied": occupied, "explored": explored}
        origin = grid.origin[:2] + lo * grid.voxel_size
        for c, img in zip(
            vox, sampler.sample([rasters[c] for c in vox], origin, grid.voxel_size, pose), strict=True
        ):
            out[channels.index(c)] = img
    if "trajectory" in channels:
        out[channels.index("trajectory")] = sampler.sample(
            [trajectory.mask], trajectory.origin, trajectory.cell, pose
        )[0]
    if "agent" in channels:
        s = obs.map_size
        r = max(1, round(agent_radius / obs.map_cell_m))
        yy, xx = np.mgrid[:s, :s]
        out[channels.index("agent")][(yy - s / 2 + 0.5) ** 2 + (xx - s / 2 + 0.5) ** 2 <= r * r] = 255
    return out
