"""What a frame trace records, and the interface its two tracers (GL and numpy) share.

The env traces every frame it draws once, on the scene grid, and reads from that one trace the
coverage (explored floor, observed volume) and, when the oracle mapper traces with the same
settings, the oracle's map (docs/architecture.md, "One step"). :class:`~.gl.GLVoxelTrace` runs the
trace in a compute shader right after the draw; :class:`~.reference.NumpyVoxelTrace` is its
reference twin on arrays (:func:`~.raycast.cast_frame` per frame); both implement
:class:`VoxelTrace` and the tests compare them on rendered frames.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, Protocol

import numpy as np

from gpocc_env.core.frame import Frame
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.voxels.trace.raycast import RayCastConfig

if TYPE_CHECKING:
    from gpocc_env.voxels.trace.gl import GLVoxelTrace

TraceLabelSource = Literal["none", "image", "ground_truth"]
TRACE_LABEL_SOURCES: tuple[str, ...] = ("none", "image", "ground_truth")


@dataclass(frozen=True, eq=False)
class TraceSpec:
    """What the trace records, on which grids.

    The floor raster and the column band default to none (a trace for a mapper alone).

    Attributes:
        grid: The scene voxel grid (world-aligned for the GL tracer).
        raycast: Free-space stride, spacing and margin, hit snap.
        floor_origin: ``[2]`` world xy of the explored-floor raster's minimum corner.
        floor_cell: Cell of that raster, metres.
        floor_mask: ``[NX, NY]`` bool, cells on the navigable floor (only these count as explored).
        floor_band: ``(z_lo, z_hi)`` world heights of surface points that explore the floor cell below.
        column_band: Voxel layers whose classes make a column an obstacle in the ``map`` observation.
        label_source: ``"none"`` (coverage only), ``"image"`` (rendered labels) or ``"ground_truth"``.
        ground_truth: ``[X, Y, Z]`` uint8 voxel classes, needed with ``label_source="ground_truth"``.
    """

    grid: VoxelGridSpec
    raycast: RayCastConfig
    floor_origin: np.ndarray = field(default_factory=lambda: np.zeros(2))
    floor_cell: float = 1.0
    floor_mask: np.ndarray = field(default_factory=lambda: np.zeros((1, 1), dtype=bool))
    floor_band: tuple[float, float] = (math.inf, -math.inf)
    column_band: slice = field(default_factory=lambda: slice(0, 0))
    label_source: TraceLabelSource = "none"
    ground_truth: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.label_source not in TRACE_LABEL_SOURCES:
            raise ValueError(
                f"TraceSpec.label_source must be one of {sorted(TRACE_LABEL_SOURCES)}, got {self.label_source!r}"
            )
        if self.label_source == "ground_truth" and (
            self.ground_truth is None or self.ground_truth.shape != self.grid.shape
        ):
            raise ValueError("TraceSpec: label_source='ground_truth' needs ground_truth of the grid's shape")
        if self.floor_mask.ndim != 2 or self.floor_mask.dtype != bool:
            raise ValueError(f"TraceSpec.floor_mask must be a 2D bool array, got {self.floor_mask.dtype}")


class VoxelTrace(Protocol):
    """What the frames of an episode observed on the scene grid (see the module docstring).

    Every read is of the state since the last :meth:`reset`; arrays are read-only.
    """

    spec: TraceSpec

    @property
    def draw_trace(self) -> GLVoxelTrace | None:
        """The trace to hand to ``SceneRenderer.render(trace=...)``: each frame is then traced right
        after its draw (GL), and :meth:`record_captured` has nothing left to do. None: numpy."""
        ...

    @property
    def needs_label_images(self) -> bool:
        """Whether the frames handed to :meth:`record_captured` must carry their label image."""
        ...

    def reset(self) -> None:
        """Forget everything observed (a new episode)."""
        ...

    def trace_frame(self, frame: Frame) -> None:
        """Trace one frame (its depth, its labels with ``label_source="image"``, its pose and camera)."""
        ...

    def record_captured(self, frames: Sequence[Frame]) -> None:
        """Trace the frames the env just captured (drawn with :attr:`draw_trace` when it is not None)."""
        ...

    def counts(self) -> tuple[int, int]:
        """``(observed voxels, explored floor cells)``."""
        ...

    def observed(self) -> np.ndarray:
        """``[X, Y, Z]`` bool: voxels a ray hit or passed through."""
        ...

    def labels(self) -> np.ndarray:
        """``[X, Y, Z]`` uint8: the highest-priority class any hit gave each voxel (0 = none)."""
        ...

    def explored(self) -> np.ndarray:
        """``[NX, NY]`` bool: explored floor cells."""
        ...

    def columns(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(occupied [X, Y], observed [X, Y])`` bool column rasters, or None where not kept."""
        ...

    def release(self) -> None:
        """Free what the trace holds (safe to call twice)."""
        ...
