"""Exploration coverage: explored floor area (Active Neural SLAM) and observed volume.

- Explored area: the scene's navigable floor is rasterised in ``cell_m`` cells (ANS: 5 cm). A cell is
  explored once a surface point seen by any camera, between ``floor - 0.1 m`` and the agent's height,
  projects into it (the floor itself, or an obstacle seen as occupied: ANS's explored map is the
  top-down projection of the observed point cloud). The ratio divides by the floor polygons' area.
- Observed volume: voxels of the scene grid that a ray hit or passed through (:mod:`..mappers.raycast`),
  times the voxel volume.

Both only grow during an episode: the tracker only ever sets cells.

With a GL voxel trace bound (:meth:`CoverageTracker.bind_trace`, the env's default), the same
quantities live in the trace's buffers: the env traces each frame right after drawing it, and the
tracker reads two counters per step instead of tracing in numpy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.core.limits import check_raster_cells
from gpocc_env.mappers.protocol import Frame
from gpocc_env.mappers.raycast import RayCastConfig, cast_frame_cached
from gpocc_env.scenes.scene import SemanticScene

if TYPE_CHECKING:
    from gpocc_env.render.voxel_trace import GLVoxelTrace

_BELOW_FLOOR_M = 0.1  # hits are pushed 1 cm into surfaces; keep floor hits in the band


@dataclass(frozen=True)
class CoverageStats:
    """Attributes:
    explored_m2: Explored navigable floor area, m^2.
    explored_ratio: ``explored_m2`` over the navigable floor area, 0..1.
    observed_m3: Observed volume, m^3.
    """

    explored_m2: float
    explored_ratio: float
    observed_m3: float


class CoverageTracker:
    """Accumulates coverage over an episode (see the module docstring).

    Args:
        scene: The scene (its floor polygons and floor height).
        scene_grid: The world-aligned scene voxel grid.
        cell_m: Cell of the explored-area raster, metres.
        max_height_m: Points higher than this above the floor do not count as explored floor.
        raycast: How frames are traced for the observed volume.
    """

    def __init__(
        self,
        scene: SemanticScene,
        scene_grid: VoxelGridSpec,
        cell_m: float,
        max_height_m: float,
        raycast: RayCastConfig,
    ) -> None:
        self.grid = scene_grid
        self.cell = float(cell_m)
        self.raycast = raycast
        self.z_band = (scene.floor_z - _BELOW_FLOOR_M, scene.floor_z + max_height_m)
        bounds = scene.bounds
        self.origin = np.floor(bounds[0, :2] / self.cell) * self.cell  # [2] world xy
        counts = np.maximum(np.ceil((bounds[1, :2] - self.origin) / self.cell), 1)
        check_raster_cells(
            counts.tolist(), self.cell, "CoverageTracker: the explored-area raster", "coverage_cell_m"
        )
        shape = counts.astype(np.int64)
        ii, jj = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
        centers = self.origin + (np.stack([ii.ravel(), jj.ravel()], axis=-1) + 0.5) * self.cell
        self.floor = scene.contains_xy(centers).reshape(tuple(shape))  # [NX, NY] bool
        self.floor.setflags(write=False)
        self.floor_area_m2 = float(self.floor.sum()) * self.cell**2
        if self.floor_area_m2 <= 0:
            raise ValueError(
                f"CoverageTracker: scene {scene.name!r} has no floor area inside its floor polygons"
            )
        self.explored = np.zeros(self.floor.shape, dtype=bool)
        self.observed = np.zeros(scene_grid.num_voxels, dtype=bool)
        self.trace: GLVoxelTrace | None = None

    def bind_trace(self, trace: GLVoxelTrace | None) -> None:
        """Keep the coverage in ``trace`` (built from :meth:`trace_floor`), or in numpy again (None)."""
        if trace is not None and (trace.spec.grid != self.grid or trace.spec.raycast != self.raycast):
            raise ValueError("CoverageTracker.bind_trace: the trace has another grid or ray-cast config")
        self.trace = trace

    def trace_floor(self) -> dict[str, object]:
        """The floor-raster fields of a :class:`~gpocc_env.render.voxel_trace.TraceSpec` for this tracker."""
        return {
            "floor_origin": self.origin,
            "floor_cell": self.cell,
            "floor_mask": np.asarray(self.floor),
            "floor_band": self.z_band,
        }

    def reset(self) -> None:
        self.explored[:] = False
        self.observed[:] = False
        if self.trace is not None:
            self.trace.reset()

    def update(self, frames: Sequence[Frame]) -> None:
        """Add what the frames saw (frames the bound trace already traced are skipped)."""
        if self.trace is not None:
            for frame in frames:
                if frame.traced_by is not self.trace:
                    self.trace.trace_images(frame.depth, frame.labels, frame.cam_to_world)
            return
        nx, ny = self.floor.shape
        for frame in frames:
            fv = cast_frame_cached(frame.depth, frame.intrinsics, frame.cam_to_world, self.grid, self.raycast)
            self.observed[fv.free_index] = True
            self.observed[fv.hit_index[fv.hit_index >= 0]] = True
            pts = fv.hit_points
            band = (pts[:, 2] >= self.z_band[0]) & (pts[:, 2] <= self.z_band[1])
            ij = np.floor((pts[band, :2] - self.origin) / self.cell).astype(np.int64)
            ok = (ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)
            self.explored[ij[ok, 0], ij[ok, 1]] = True

    def stats(self) -> CoverageStats:
        if self.trace is not None:  # the trace counts its cells' 0 -> 1 transitions
            observed, explored = self.trace.counts()
        else:
            observed = int(np.count_nonzero(self.observed))
            explored = int(np.count_nonzero(self.explored & self.floor))
        explored_m2 = float(explored) * self.cell**2
        observed_m3 = float(observed) * self.grid.voxel_size**3
        return CoverageStats(explored_m2, min(explored_m2 / self.floor_area_m2, 1.0), observed_m3)

    def observed_mask(self) -> np.ndarray:
        """``[X, Y, Z]`` bool view: voxels observed so far this episode (the embodied protocol's mask)."""
        if self.trace is not None:
            return self.trace.observed()
        view = self.observed.reshape(self.grid.shape)
        view.flags.writeable = False
        return view
