"""Per-step surround mappers for the driving env: the oracle and the depth back-projection baseline.

Both are :class:`~gpocc_env.mappers.base.MapperBase` mappers over the outdoor classes
(17 channels: empty + SurroundOcc's 16). The map is that of the frames of the latest
:meth:`~SurroundMapper.update`, the six synchronised surround views of one step: the per-frame
setting of SurroundOcc's nuScenes protocol (paper, nuScenes experiments), which also keeps moving
traffic from leaving trails. Every pixel with depth is back-projected (exact rendered depth) and
its voxel on the queried region is occupied; where several points of different classes fall in one
voxel, the outdoor priority rule of the ground truth decides
(:data:`gpocc_env.scenes.streets.ground_truth.OUTDOOR_PRIORITY`).

- ``label_source="image"`` (:class:`SurroundOracleMapper`): a point's class is the rendered label
  image's: exact geometry and classes of everything visible, the upper bound of a camera mapper.
- ``label_source="height"`` (:class:`DepthBackprojectionMapper`): geometry only, from depth; a
  point within ``ground_band_m`` of the road plane is ``driveable_surface``, anything higher
  ``manmade`` (the two most common classes of the streets): what back-projected depth alone gives.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from gpocc_env.core.classes import OUTDOOR_DYNAMIC_CLASSES, OUTDOOR_NUM_CLASSES, OutdoorClassId
from gpocc_env.core.config import StrictConfig
from gpocc_env.core.frame import Frame
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.mappers.base import MapperBase
from gpocc_env.scenes.streets.ground_truth import OUTDOOR_PRIORITY, sample_yawed
from gpocc_env.voxels.trace import RayCastConfig, cast_frame

SurroundLabelSource = Literal["image", "height"]

_HIT_SNAP_M = 1e-3  # as RayCastConfig.hit_snap_m: a point on a voxel face goes to the voxel above it


def _outdoor_rank() -> np.ndarray:
    """``[256]`` uint8 priority rank of each class id (uint8: numpy sorts 8-bit keys with a radix sort)."""
    rank = np.zeros(256, dtype=np.uint8)
    for r, c in enumerate(OUTDOOR_PRIORITY, start=1):
        rank[c] = r
    return rank


@dataclass(frozen=True)
class SurroundMapperConfig(StrictConfig):
    """Attributes:
    label_source: ``"image"`` (oracle) or ``"height"`` (depth back-projection baseline).
    ground_band_m: Points below this height (world z, metres; the road is z = 0) are ground with ``"height"``.
    pixel_stride: Free space for :meth:`SurroundMapper.observed` is traced every this many pixels.
    memory: Keep the static classes of every step so far on the scene grid (highest priority per
        voxel wins; the streaming upper bound); the moving classes (vehicles, people) still come from
        the latest step only. False: the map is the latest step's.
    """

    label_source: SurroundLabelSource = "image"
    ground_band_m: float = 0.3
    pixel_stride: int = 8
    memory: bool = False

    def __post_init__(self) -> None:
        if self.label_source not in ("image", "height"):
            raise ValueError(
                f"SurroundMapperConfig.label_source must be 'image' or 'height', got {self.label_source!r}"
            )
        if not self.ground_band_m > 0:
            raise ValueError(f"SurroundMapperConfig.ground_band_m must be positive, got {self.ground_band_m}")
        if not (isinstance(self.pixel_stride, int) and self.pixel_stride >= 1):
            raise ValueError(
                f"SurroundMapperConfig.pixel_stride must be an int >= 1, got {self.pixel_stride!r}"
            )


class SurroundMapper(MapperBase):
    """Back-projects the latest step's surround frames (see the module docstring)."""

    num_classes: int = OUTDOOR_NUM_CLASSES

    def __init__(self, config: SurroundMapperConfig | None = None, **kwargs: object) -> None:
        if config is not None and kwargs:
            raise ValueError("SurroundMapper: pass either config or keyword arguments, not both")
        SurroundMapperConfig.check_keys(kwargs)
        self.config = config or SurroundMapperConfig(**kwargs)  # type: ignore[arg-type]
        self._rank = _outdoor_rank()
        self._dynamic = np.zeros(256, dtype=bool)
        self._dynamic[list(OUTDOOR_DYNAMIC_CLASSES)] = True
        self._static = np.zeros(0, dtype=np.uint8)
        self._grid: VoxelGridSpec | None = None
        self._points = np.zeros((0, 3), np.float32)  # [N, 3] world points of the latest step
        self._classes = np.zeros(0, dtype=np.uint8)  # [N] their classes
        self._frames: list[Frame] = []

    @property
    def needs_labels(self) -> bool:
        """Whether frames must carry the rendered label image."""
        return self.config.label_source == "image"

    def reset(self, scene_grid: VoxelGridSpec) -> None:
        self._grid = scene_grid
        self._points, self._classes, self._frames = np.zeros((0, 3), np.float32), np.zeros(0, np.uint8), []
        if self.config.memory:
            if not np.allclose(scene_grid.rotation, np.eye(3)):
                raise ValueError("SurroundMapper(memory=True): the scene grid must be world-aligned")
            self._static = np.zeros(scene_grid.num_voxels, dtype=np.uint8)  # [X*Y*Z] class, 0 = none

    def update(self, frames: Sequence[Frame]) -> None:
        if self._grid is None:
            raise RuntimeError("SurroundMapper.update: call reset(scene_grid) first")
        points, classes = [], []
        for frame in frames:
            depth = np.asarray(frame.depth, dtype=np.float32).reshape(-1)
            valid = np.flatnonzero(depth > 0)
            d = depth[valid]
            rays = _rays_z1(frame)  # [2, H * W] x / z and y / z of every pixel
            pts = _rigid(rays[0, valid] * d, rays[1, valid] * d, d, frame.cam_to_world)  # [3, N] world
            if self.needs_labels:
                if frame.labels is None:
                    raise ValueError(
                        "SurroundOracleMapper.update: frame has no label image (render 'labels')"
                    )
                cls = np.asarray(frame.labels).reshape(-1)[valid]
            else:
                cls = np.where(
                    pts[2] < self.config.ground_band_m,
                    np.uint8(OutdoorClassId.DRIVEABLE_SURFACE),
                    np.uint8(OutdoorClassId.MANMADE),
                ).astype(np.uint8)
            keep = (cls > 0) & (cls < OUTDOOR_NUM_CLASSES)
            if not keep.all():
                pts, cls = pts[:, keep], cls[keep]
            points.append(pts)
            classes.append(cls)
        self._points = np.concatenate(points, axis=1).T if points else np.zeros((0, 3), np.float32)
        self._classes = np.concatenate(classes) if classes else np.zeros(0, dtype=np.uint8)
        self._frames = list(frames)
        if self.config.memory:
            moving = self._dynamic[self._classes]
            self._remember(self._points[~moving], self._classes[~moving])
            self._points, self._classes = self._points[moving], self._classes[moving]

    def _remember(
        self, points: np.ndarray, classes: np.ndarray
    ) -> None:  # points: [N, 3] world; classes: [N]
        """Raise each scene-grid voxel's remembered class to the highest-priority one of its points."""
        assert self._grid is not None
        flat = _flat_index(self._grid, points)
        ok = flat >= 0
        idx, cls = flat[ok], classes[ok]
        up = self._rank[cls] > self._rank[self._static[idx]]
        idx, cls = idx[up], cls[up]
        order = np.argsort(self._rank[cls], kind="stable")
        self._static[idx[order]] = cls[order]

    def labels(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z]`` uint8 class ids on ``region`` (default: the scene grid); 0 where no point fell."""
        grid = self._region(region)
        if self.config.memory:
            assert self._grid is not None
            static = self._static.reshape(self._grid.shape)
            if grid == self._grid:
                out = static.reshape(-1).copy()
            else:
                out = sample_yawed(self._grid, static, grid).reshape(-1)
        else:
            out = np.zeros(grid.num_voxels, dtype=np.uint8)
        flat = _flat_index(grid, self._points)
        inside = flat >= 0
        idx, cls = flat[inside], self._classes[inside]
        # The highest-priority class is written last (a stable radix sort of the 8-bit ranks).
        if self.config.memory:  # only where the point outranks the remembered class
            up = self._rank[cls] > self._rank[out[idx]]
            idx, cls = idx[up], cls[up]
        order = np.argsort(self._rank[cls], kind="stable")
        out[idx[order]] = cls[order]
        return out.reshape(grid.shape)

    def occupancy(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z, 17]`` float32 one-hot class probabilities on ``region``."""
        return np.eye(OUTDOOR_NUM_CLASSES, dtype=np.float32)[self.labels(region)]

    def observed(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z]`` bool: voxels hit or seen through by the latest step's frames."""
        grid = self._region(region)
        seen = np.zeros(grid.num_voxels, dtype=bool)
        cfg = RayCastConfig(pixel_stride=self.config.pixel_stride)
        for frame in self._frames:
            fv = cast_frame(frame.depth, frame.intrinsics, frame.cam_to_world, grid, cfg)
            seen[fv.free_index] = True
            seen[fv.hit_index[fv.hit_index >= 0]] = True
        return seen.reshape(grid.shape)

    def close(self) -> None:
        self._grid = None
        self._static = np.zeros(0, dtype=np.uint8)
        self._points, self._classes, self._frames = (
            np.zeros((0, 3), np.float32),
            np.zeros(0, dtype=np.uint8),
            [],
        )

    def _region(self, region: VoxelGridSpec | None) -> VoxelGridSpec:
        if self._grid is None:
            raise RuntimeError("SurroundMapper: call reset(scene_grid) first")
        return self._grid if region is None else region


class SurroundOracleMapper(SurroundMapper):
    """The oracle: rendered depth and labels of the step's six views (``label_source="image"``)."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__(_config("image", kwargs))


class DepthBackprojectionMapper(SurroundMapper):
    """The depth back-projection baseline: geometry from depth, class from height (``label_source="height"``)."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__(_config("height", kwargs))


def _rigid(x: np.ndarray, y: np.ndarray, z: np.ndarray, transform: np.ndarray) -> np.ndarray:
    """``[3, N]`` float32 ``R @ p + t`` of the points ``(x, y, z)`` (``[N]`` each), axis by axis.

    A BLAS ``(N, 3) @ (3, 3)`` call costs 10-20x more than this on a busy 2-core CPU.
    """
    r = transform[:3, :3].astype(np.float32)
    t = transform[:3, 3].astype(np.float32)
    return np.stack([r[i, 0] * x + r[i, 1] * y + r[i, 2] * z + t[i] for i in range(3)])


def _flat_index(grid: VoxelGridSpec, points: np.ndarray) -> np.ndarray:  # points: [N, 3] world
    """``[N]`` C-order flat voxel index on ``grid``, -1 outside (:func:`flat_voxel_index` in float32, no matmul).

    Points are first moved up by ``_HIT_SNAP_M`` along every world axis, as the ray caster does.
    """
    o = (grid.origin - _HIT_SNAP_M).astype(np.float32)
    r = (grid.rotation / grid.voxel_size).astype(np.float32)  # grid coordinate i = (p - o) . column i / voxel
    x, y, z = points[:, 0] - o[0], points[:, 1] - o[1], points[:, 2] - o[2]
    nx, ny, nz = grid.shape
    if abs(grid.rotation[2, 2] - 1.0) < 1e-12:  # yawed only (the ego grid): z is its own axis
        coords = (r[0, 0] * x + r[1, 0] * y, r[0, 1] * x + r[1, 1] * y, r[2, 2] * z)
    else:
        coords = tuple(r[0, i] * x + r[1, i] * y + r[2, i] * z for i in range(3))
    g = [np.floor(c).astype(np.int32) for c in coords]
    inside = (g[0] >= 0) & (g[0] < nx) & (g[1] >= 0) & (g[1] < ny) & (g[2] >= 0) & (g[2] < nz)
    flat = (g[0].astype(np.int64) * ny + g[1]) * nz + g[2]
    flat[~inside] = -1
    return flat


def _config(label_source: SurroundLabelSource, kwargs: dict[str, object]) -> SurroundMapperConfig:
    """The config of a subclass that fixes ``label_source``; other keys must be config fields."""
    SurroundMapperConfig.check_keys(kwargs)
    if "label_source" in kwargs:
        raise ValueError(
            f"this mapper's label_source is {label_source!r}; use SurroundMapper(label_source=...)"
        )
    return SurroundMapperConfig(label_source=label_source, **kwargs)  # type: ignore[arg-type]


_RAYS: dict[tuple, np.ndarray] = {}


def _rays_z1(frame: Frame) -> np.ndarray:
    """``[2, H * W]`` float32 x and y of the camera-frame rays with z = 1, row-major (cached per intrinsics)."""
    from gpocc_env.core.camera import pixel_rays

    key = (frame.intrinsics,)
    if key not in _RAYS:
        rays = pixel_rays(frame.intrinsics, normalize=False).reshape(-1, 3)[:, :2]
        _RAYS[key] = np.ascontiguousarray(rays.T, dtype=np.float32)
    return _RAYS[key]


def labels_reference(
    points: np.ndarray,  # [N, 3] world
    classes: np.ndarray,  # [N] uint8
    region: VoxelGridSpec,
) -> np.ndarray:
    """Loop version of :meth:`SurroundMapper.labels` (per point, keep the higher-priority class; for tests)."""
    rank = _outdoor_rank()
    out = np.zeros(region.shape, dtype=np.uint8)
    for p, c in zip(points, classes, strict=True):
        g = np.floor(region.world_to_grid((p + _HIT_SNAP_M)[None])[0]).astype(int)
        if np.all(g >= 0) and np.all(g < region.shape) and rank[c] > rank[out[tuple(g)]]:
            out[tuple(g)] = c
    return out
