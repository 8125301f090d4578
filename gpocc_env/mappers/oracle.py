"""The oracle mapper: back-projects the rendered depth and label images into the scene grid.

It is the upper bound of any learned mapper (exact depth, exact classes) and the fast mode for RL.
Per voxel it keeps the evidence of the frames so far, traced by :mod:`gpocc_env.voxels.trace`: the
class of the surface hits that fell in it, and whether any ray observed it (hit or seen through).
A voxel that was ever hit stays occupied: the scenes are static, and free-space samples that graze
a surface's voxel must not erase it.

``label_source="ground_truth"`` takes a hit voxel's class from the voxelised ground truth (handed over
with :meth:`OracleMapper.attach_ground_truth`) instead of the rendered label image: the same map
wherever the label image and the voxelizer agree, and one render pass less per frame (the env then
renders RGB and depth only), for RL runs that only need the fast oracle.

Where surfaces of several classes fall in one voxel, the voxel keeps the highest-priority class any
frame hit it with: the voxelizer's rule (:mod:`gpocc_env.voxels.priority`, "the smaller, more
specific thing wins"), so that the oracle agrees with the ground truth it is scored against.

The oracle's map *is* a frame trace. When the env traces its frames with the oracle's ray-cast
settings (the default), the oracle reads its map from the env's trace (:meth:`OracleMapper.
shared_trace_labels`, :meth:`OracleMapper.use_trace`): every frame is traced once, for coverage and
the map together, on the GL side by default. Otherwise (used alone, or with other settings) it
traces the frames of :meth:`OracleMapper.update` in its own numpy trace.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from gpocc_env.core.classes import EMPTY, NUM_CLASSES
from gpocc_env.core.config import StrictConfig
from gpocc_env.core.frame import Frame
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.mappers.base import MapperBase
from gpocc_env.voxels.trace import (
    NumpyVoxelTrace,
    RayCastConfig,
    TraceLabelSource,
    TraceSpec,
    VoxelTrace,
    flat_voxel_index,
)

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class OracleMapperConfig(StrictConfig):
    """Attributes:
    raycast: How densely each frame is traced (free-space stride and spacing).
    label_source: ``"image"`` (the rendered label image, default) or ``"ground_truth"`` (the voxel labels).
    """

    raycast: RayCastConfig = field(default_factory=RayCastConfig)
    label_source: Literal["image", "ground_truth"] = "image"

    def __post_init__(self) -> None:
        if self.label_source not in ("image", "ground_truth"):
            raise ValueError(
                f"OracleMapperConfig.label_source must be 'image' or 'ground_truth', got {self.label_source!r}"
            )


class OracleMapper(MapperBase):
    """Ground-truth depth + labels -> per-voxel class evidence on the scene grid (see the module docstring)."""

    def __init__(
        self,
        config: OracleMapperConfig | None = None,
        label_source: Literal["image", "ground_truth"] | None = None,
        **raycast: Any,
    ) -> None:
        """Args:
        config: The full config.
        label_source: Shortcut for ``OracleMapperConfig.label_source``, when no config is given.
        **raycast: Shortcut for :class:`RayCastConfig` fields (``pixel_stride=2``), when no config is given.
        """
        if config is not None and (raycast or label_source is not None):
            raise ValueError("OracleMapper: pass either config or keyword arguments, not both")
        self.config = config or OracleMapperConfig(
            raycast=RayCastConfig(**raycast), label_source=label_source or "image"
        )
        self._gt_labels: np.ndarray | None = None  # [X, Y, Z] uint8, label_source="ground_truth"
        self._gt_grid: VoxelGridSpec | None = None
        self._grid: VoxelGridSpec | None = None
        self._shared: VoxelTrace | None = None  # the env's trace, when it traces with our settings
        self._state: VoxelTrace | None = None  # where this episode's map lives (None: ground truth missing)

    @property
    def needs_labels(self) -> bool:
        """Whether frames must carry the rendered label image (the env skips that render pass otherwise)."""
        return self.config.label_source == "image"

    def attach_ground_truth(self, grid: VoxelGridSpec, labels: np.ndarray) -> None:  # labels: [X, Y, Z] uint8
        """Hand over the scene's voxel ground truth (used with ``label_source="ground_truth"``)."""
        labels = np.asarray(labels, dtype=np.uint8)
        if labels.shape != grid.shape:
            raise ValueError(f"OracleMapper.attach_ground_truth: labels {labels.shape} != grid {grid.shape}")
        self._gt_grid, self._gt_labels = grid, labels

    def shared_trace_labels(self, raycast: RayCastConfig) -> TraceLabelSource | None:
        if raycast != self.config.raycast:
            logger.info("oracle mapper traces with its own ray-cast config: it stays in numpy")
            return None
        return self.config.label_source

    def use_trace(self, trace: VoxelTrace | None) -> None:
        """Read the map from ``trace`` from the next :meth:`reset` on a grid equal to the trace's (None: own trace)."""
        if trace is not None and (
            trace.spec.raycast != self.config.raycast or trace.spec.label_source != self.config.label_source
        ):
            raise ValueError(
                "OracleMapper.use_trace: the trace traces with another ray-cast config or label source "
                f"({trace.spec.label_source!r}, mapper: {self.config.label_source!r})"
            )
        self._shared = trace

    @property
    def trace(self) -> VoxelTrace | None:
        """The trace this episode's map lives in (the env's, or the mapper's own), None before :meth:`reset`."""
        return self._state

    @property
    def traced(self) -> bool:
        """Whether this episode's map is the env's trace (decided at :meth:`reset`)."""
        return self._state is not None and self._state is self._shared

    # --- protocol -----------------------------------------------------------------------------
    def reset(self, scene_grid: VoxelGridSpec) -> None:
        """Start an episode; the env resets its shared trace itself."""
        self._grid = scene_grid
        if self._shared is not None and self._shared.spec.grid == scene_grid:
            self._state = self._shared
        else:
            self._state = self._own_trace(scene_grid)

    def update(self, frames: Sequence[Frame]) -> None:
        grid = self._require_grid("update")
        if self.traced:  # the env traced these frames into the shared trace already
            return
        if self._state is None:
            self._state = self._own_trace(grid)
            if self._state is None:
                raise RuntimeError(
                    "OracleMapper(label_source='ground_truth'): call attach_ground_truth(scene_grid, labels) "
                    "for the grid passed to reset() first"
                )
        self._state.record_captured(frames)

    def labels(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z]`` uint8 class ids on ``region`` (default: the scene grid); 0 where nothing was hit.

        On the scene grid this is a read-only view of the mapper's state (no copy): the fast path the
        env uses every step.
        """
        grid = self._require_grid("labels")
        state = self._state.labels() if self._state is not None else _empty(grid, np.uint8)
        if region is None or region == grid:
            return state
        return self._sample(state.reshape(-1), region, EMPTY)

    def occupancy(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        ids = self.labels(region)
        return np.eye(NUM_CLASSES, dtype=np.float32)[ids]

    def observed(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        grid = self._require_grid("observed")
        state = self._state.observed() if self._state is not None else _empty(grid, np.bool_)
        if region is None or region == grid:
            return state
        return self._sample(state.reshape(-1), region, False)

    def columns(self, band: slice) -> tuple[np.ndarray, np.ndarray] | None:
        """The trace's column rasters when it keeps them for ``band`` (the GL trace), else None."""
        if self._state is None or band != self._state.spec.column_band:
            return None
        return self._state.columns()

    def close(self) -> None:
        self._shared = None
        self._state = None
        self._grid = None

    # --- helpers ------------------------------------------------------------------------------
    def _own_trace(self, grid: VoxelGridSpec) -> NumpyVoxelTrace | None:
        """A numpy trace of the mapper's own on ``grid`` (None: the ground truth it needs is missing)."""
        truth = None
        if self.config.label_source == "ground_truth":
            if self._gt_labels is None or self._gt_grid != grid:
                return None
            truth = self._gt_labels
        spec = TraceSpec(grid, self.config.raycast, label_source=self.config.label_source, ground_truth=truth)
        return NumpyVoxelTrace(spec)

    def _require_grid(self, what: str) -> VoxelGridSpec:
        if self._grid is None:
            raise RuntimeError(f"OracleMapper.{what}: call reset(scene_grid) first")
        return self._grid

    def _sample(self, values: np.ndarray, region: VoxelGridSpec, fill: object) -> np.ndarray:
        """Nearest-voxel lookup of a flat scene-grid array at ``region``'s voxel centres."""
        flat = flat_voxel_index(self._require_grid("sample"), region.centers().reshape(-1, 3))
        out = np.where(flat >= 0, values[np.maximum(flat, 0)], fill)
        return out.astype(values.dtype).reshape(region.shape)


def _empty(grid: VoxelGridSpec, dtype: type) -> np.ndarray:
    out = np.zeros(grid.shape, dtype=dtype)
    out.flags.writeable = False
    return out


def make_oracle_mapper(**kwargs: Any) -> OracleMapper:
    """``make_mapper("oracle", **kwargs)``: an :class:`OracleMapper`, its arguments checked with clear errors.

    Raises:
        ValueError: Unknown or invalid keyword arguments (the message lists the valid ones).
    """
    raycast = sorted(f.name for f in dataclasses.fields(RayCastConfig))
    unknown = sorted(set(kwargs) - {"config", "label_source", *raycast})
    if unknown:
        raise ValueError(
            f"mapper='oracle': unknown mapper_kwargs {unknown}; valid keys are "
            f"{['config', 'label_source', *raycast]} (RayCastConfig fields: {raycast})"
        )
    try:
        return OracleMapper(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"mapper='oracle': invalid mapper_kwargs ({exc})") from exc
