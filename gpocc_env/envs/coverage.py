"""Exploration coverage: explored floor area (Active Neural SLAM) and observed volume.

- Explored area: the scene's navigable floor is rasterised in ``cell_m`` cells (ANS: 5 cm). A cell is
  explored once a surface point seen by any camera, between ``floor - 0.1 m`` and the agent's height,
  projects into it (the floor itself, or an obstacle seen as occupied: ANS's explored map is the
  top-down projection of the observed point cloud). The ratio divides by the floor polygons' area.
- Observed volume: voxels of the scene grid that a ray hit or passed through, times the voxel volume.

Both only grow during an episode. The cells and voxels are marked by the env's frame trace
(:mod:`gpocc_env.voxels.trace`; the tracker defines its floor raster, :meth:`CoverageTracker.
trace_floor`): on the GL side the tracker reads two counters per step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.core.limits import check_raster_cells
from gpocc_env.scenes.scene import SemanticScene
from gpocc_env.voxels.trace import RayCastConfig, TraceLabelSource, TraceSpec, VoxelTrace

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
    """The explored-floor raster of a scene, and the coverage of an episode's trace (module docstring).

    Args:
        scene: The scene (its floor polygons and floor height).
        scene_grid: The world-aligned scene voxel grid.
        cell_m: Cell of the explored-area raster, metres.
        max_height_m: Points higher than this above the floor do not count as explored floor.
    """

    def __init__(
        self,
        scene: SemanticScene,
        scene_grid: VoxelGridSpec,
        cell_m: float,
        max_height_m: float,
    ) -> None:
        self.grid = scene_grid
        self.cell = float(cell_m)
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

    def trace_spec(
        self,
        raycast: RayCastConfig,
        column_band: slice,
        label_source: TraceLabelSource = "none",
        ground_truth: np.ndarray | None = None,  # [X, Y, Z] uint8, label_source="ground_truth"
    ) -> TraceSpec:
        """The :class:`~gpocc_env.voxels.trace.TraceSpec` of a trace on this tracker's grid and floor raster."""
        return TraceSpec(
            self.grid,
            raycast,
            self.origin,
            self.cell,
            np.asarray(self.floor),
            self.z_band,
            column_band,
            label_source,
            ground_truth,
        )

    def trace_floor(self) -> dict[str, Any]:
        """The floor-raster fields of a :class:`~gpocc_env.voxels.trace.TraceSpec` for this tracker."""
        return {
            "floor_origin": self.origin,
            "floor_cell": self.cell,
            "floor_mask": np.asarray(self.floor),
            "floor_band": self.z_band,
        }

    def stats(self, trace: VoxelTrace) -> CoverageStats:
        """The coverage of the episode so far, from the trace built with :meth:`trace_floor`."""
        observed, explored = trace.counts()  # explored: floor cells only
        explored_m2 = float(explored) * self.cell**2
        observed_m3 = float(observed) * self.grid.voxel_size**3
        return CoverageStats(explored_m2, min(explored_m2 / self.floor_area_m2, 1.0), observed_m3)
