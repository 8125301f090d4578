"""The oracle mapper: back-projects the rendered depth and label images into the scene grid.

It is the upper bound of any learned mapper (exact depth, exact classes) and the fast mode for RL.
Per voxel it keeps the evidence of the frames so far (:mod:`.raycast`): the class of the latest
surface hit that fell in it, and whether any ray observed it (hit or seen through). A voxel that
was ever hit stays occupied: the scenes are static, and free-space samples that graze a surface's
voxel must not erase it.

``label_source="ground_truth"`` takes a hit voxel's class from the voxelised ground truth (handed over
with :meth:`OracleMapper.attach_ground_truth`) instead of the rendered label image: the same map
wherever the label image and the voxelizer agree, and one render pass less per frame (the env then
renders RGB and depth only), for RL runs that only need the fast oracle.

Where surfaces of several classes fall in one voxel, the voxel keeps the highest-priority class any
frame hit it with: the voxelizer's rule (:mod:`gpocc_env.voxels.priority`, "the smaller, more
specific thing wins"), so that the oracle agrees with the ground truth it is scored against, and
an order-free rule that the GL voxel trace (:mod:`gpocc_env.render.voxel_trace`) computes with an
atomic max.

Bound to a GL voxel trace (:meth:`OracleMapper.bind_trace`, what the env does by default), the state
lives in the trace's buffers: frames the env traced right after drawing them are skipped, other
frames are uploaded and traced, and the state is read back when asked for.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from gpocc_env.core.classes import EMPTY, IGNORE, NUM_CLASSES
from gpocc_env.core.config import StrictConfig
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.mappers.protocol import Frame
from gpocc_env.mappers.raycast import RayCastConfig, cast_frame_cached, flat_voxel_index
from gpocc_env.voxels.priority import priority_rank

if TYPE_CHECKING:
    from gpocc_env.render.voxel_trace import GLVoxelTrace

_PRIORITY_RANK = np.array([priority_rank(c) for c in range(256)], dtype=np.int64)  # class id -> rank
_PRIORITY_RANK.setflags(write=False)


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


class OracleMapper:
    """Ground-truth depth + labels -> per-voxel class evidence on the scene grid (see the module docstring)."""

    def __init__(
        self,
        config: OracleMapperConfig | None = None,
        label_source: Literal["image", "ground_truth"] | None = None,
        **raycast: object,
    ) -> None:
        """Args:
        config: The full config.
        label_source: Shortcut for ``OracleMapperConfig.label_source``, when no config is given.
        **raycast: Shortcut for :class:`RayCastConfig` fields (``pixel_stride=2``), when no config is given.
        """
        if config is not None and (raycast or label_source is not None):
            raise ValueError("OracleMapper: pass either config or keyword arguments, not both")
        self.config = config or OracleMapperConfig(
            raycast=RayCastConfig(**raycast),  # type: ignore[arg-type]
            label_source=label_source or "image",
        )
        self._gt_labels: np.ndarray | None = None  # [X*Y*Z] uint8, label_source="ground_truth"
        self._gt_grid: VoxelGridSpec | None = None
        self._grid: VoxelGridSpec | None = None
        self._labels = np.zeros(0, dtype=np.uint8)  # [X*Y*Z] class of the latest hit, 0 = none
        self._observed = np.zeros(0, dtype=bool)  # [X*Y*Z]
        self.trace: GLVoxelTrace | None = None
        self._traced = False

    @property
    def needs_labels(self) -> bool:
        """Whether frames must carry the rendered label image (the env skips that render pass otherwise)."""
        return self.config.label_source == "image"

    def attach_ground_truth(self, grid: VoxelGridSpec, labels: np.ndarray) -> None:  # labels: [X, Y, Z] uint8
        """Hand over the scene's voxel ground truth (used with ``label_source="ground_truth"``)."""
        labels = np.asarray(labels, dtype=np.uint8)
        if labels.shape != grid.shape:
            raise ValueError(f"OracleMapper.attach_ground_truth: labels {labels.shape} != grid {grid.shape}")
        self._gt_grid, self._gt_labels = grid, labels.reshape(-1)

    def bind_trace(self, trace: GLVoxelTrace | None) -> None:
        """Keep the map in ``trace`` from the next :meth:`reset` on a grid equal to the trace's (None: numpy)."""
        if trace is not None and (
            trace.spec.raycast != self.config.raycast or trace.spec.label_source != self.config.label_source
        ):
            raise ValueError(
                "OracleMapper.bind_trace: the trace traces with another ray-cast config or label source "
                f"({trace.spec.label_source!r}, mapper: {self.config.label_source!r})"
            )
        self.trace = trace

    @property
    def traced(self) -> bool:
        """Whether the state lives in the bound GL trace for this episode (decided at :meth:`reset`)."""
        return self._traced and self.trace is not None

    # --- protocol -----------------------------------------------------------------------------
    def reset(self, scene_grid: VoxelGridSpec) -> None:
        self._grid = scene_grid
        self._traced = self.trace is not None and self.trace.spec.grid == scene_grid
        if self.traced:
            self.trace.reset()  # type: ignore[union-attr]
            self._labels = np.zeros(0, dtype=np.uint8)
            self._observed = np.zeros(0, dtype=bool)
            return
        self._labels = np.zeros(scene_grid.num_voxels, dtype=np.uint8)
        self._observed = np.zeros(scene_grid.num_voxels, dtype=bool)

    def update(self, frames: Sequence[Frame]) -> None:
        grid = self._require_grid("update")
        if self.traced:
            for frame in frames:
                if frame.traced_by is not self.trace:
                    if self.needs_labels and frame.labels is None:
                        raise ValueError(
                            "OracleMapper.update: frame has no label image (Frame.labels is None)"
                        )
                    self.trace.trace_images(frame.depth, frame.labels, frame.cam_to_world)  # type: ignore[union-attr]
            return
        if not self.needs_labels:
            self._update_from_ground_truth(grid, frames)
            return
        for frame in frames:
            if frame.labels is None:
                raise ValueError(
                    "OracleMapper.update: frame has no label image (Frame.labels is None); the oracle mapper "
                    "needs the rendered labels (render modes must include 'labels')"
                )
            fv = cast_frame_cached(
                frame.depth, frame.intrinsics, frame.cam_to_world, grid, self.config.raycast
            )
            self._observed[fv.free_index] = True
            labels = np.asarray(frame.labels).reshape(-1)[fv.hit_pixels]
            ok = (fv.hit_index >= 0) & (labels != IGNORE) & (labels != EMPTY) & (labels < NUM_CLASSES)
            self._observed[fv.hit_index[fv.hit_index >= 0]] = True
            _assign_by_priority(self._labels, fv.hit_index[ok], labels[ok])

    def labels(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z]`` uint8 class ids on ``region`` (default: the scene grid); 0 where nothing was hit.

        On the scene grid this is a read-only view of the mapper's state (no copy): the fast path the
        env uses every step.
        """
        grid = self._require_grid("labels")
        if self.traced:
            state = self.trace.labels()  # type: ignore[union-attr]
            return (
                state if region is None or region == grid else self._sample(state.reshape(-1), region, EMPTY)
            )
        if region is None or region == grid:
            view = self._labels.reshape(grid.shape)
            view.flags.writeable = False
            return view
        return self._sample(self._labels, region, fill=EMPTY)

    def occupancy(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        ids = self.labels(region)
        return np.eye(NUM_CLASSES, dtype=np.float32)[ids]

    def observed(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        grid = self._require_grid("observed")
        if self.traced:
            state = self.trace.observed()  # type: ignore[union-attr]
            return (
                state if region is None or region == grid else self._sample(state.reshape(-1), region, False)
            )
        if region is None or region == grid:
            view = self._observed.reshape(grid.shape)
            view.flags.writeable = False
            return view
        return self._sample(self._observed, region, fill=False)

    def columns(self, band: slice) -> tuple[np.ndarray, np.ndarray] | None:
        """``(occupied [X, Y], observed [X, Y])`` bool on the scene grid from the GL trace, or None.

        ``occupied``: a voxel of the column within the layers ``band`` has a class; ``observed``: some
        voxel of the column was observed. None (not traced, or another band): the caller projects
        :meth:`labels` / :meth:`observed` itself.
        """
        if not self.traced or band != self.trace.spec.column_band:  # type: ignore[union-attr]
            return None
        return self.trace.columns()  # type: ignore[union-attr]

    def close(self) -> None:
        self.trace = None
        self._grid = None
        self._labels = np.zeros(0, dtype=np.uint8)
        self._observed = np.zeros(0, dtype=bool)

    # --- helpers ------------------------------------------------------------------------------
    def _update_from_ground_truth(self, grid: VoxelGridSpec, frames: Sequence[Frame]) -> None:
        if self._gt_labels is None or self._gt_grid != grid:
            raise RuntimeError(
                "OracleMapper(label_source='ground_truth'): call attach_ground_truth(scene_grid, labels) for the "
                "grid passed to reset() first"
            )
        for frame in frames:
            fv = cast_frame_cached(
                frame.depth, frame.intrinsics, frame.cam_to_world, grid, self.config.raycast
            )
            self._observed[fv.free_index] = True
            hit = fv.hit_index[fv.hit_index >= 0]
            self._observed[hit] = True
            labels = self._gt_labels[hit]
            ok = (labels != EMPTY) & (labels < NUM_CLASSES)
            _assign_by_priority(self._labels, hit[ok], labels[ok])

    def _require_grid(self, what: str) -> VoxelGridSpec:
        if self._grid is None:
            raise RuntimeError(f"OracleMapper.{what}: call reset(scene_grid) first")
        return self._grid

    def _sample(self, values: np.ndarray, region: VoxelGridSpec, fill: object) -> np.ndarray:
        """Nearest-voxel lookup of a flat scene-grid array at ``region``'s voxel centres."""
        flat = flat_voxel_index(self._require_grid("sample"), region.centers().reshape(-1, 3))
        out = np.where(flat >= 0, values[np.maximum(flat, 0)], fill)
        return out.astype(values.dtype).reshape(region.shape)


def _assign_by_priority(
    state: np.ndarray,  # [X*Y*Z] uint8 per-voxel class, 0 = none
    index: np.ndarray,  # [N] int64 flat voxel index of each hit
    labels: np.ndarray,  # [N] uint8 class of each hit (1..11)
) -> None:
    """Raise each hit voxel's class to the highest-priority one among its state and its hits.

    Hits that outrank the voxel's class are sorted by rank (stable), so that each voxel's best hit is
    written last: NumPy's fancy assignment with repeated indices keeps the last value (it walks the
    index array in order for 1D assignments).
    """
    rank = _PRIORITY_RANK[labels]
    up = rank > _PRIORITY_RANK[state[index]]
    index, labels, rank = index[up], labels[up], rank[up]
    order = np.argsort(rank, kind="stable")
    state[index[order]] = labels[order]
