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
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from gpocc_env.core.classes import EMPTY, IGNORE, NUM_CLASSES
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.mappers.protocol import Frame
from gpocc_env.mappers.raycast import RayCastConfig, cast_frame_cached, flat_voxel_index


@dataclass(frozen=True)
class OracleMapperConfig:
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

    # --- protocol -----------------------------------------------------------------------------
    def reset(self, scene_grid: VoxelGridSpec) -> None:
        self._grid = scene_grid
        self._labels = np.zeros(scene_grid.num_voxels, dtype=np.uint8)
        self._observed = np.zeros(scene_grid.num_voxels, dtype=bool)

    def update(self, frames: Sequence[Frame]) -> None:
        grid = self._require_grid("update")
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
            self._labels[fv.hit_index[ok]] = labels[ok]

    def labels(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z]`` uint8 class ids on ``region`` (default: the scene grid); 0 where nothing was hit.

        On the scene grid this is a read-only view of the mapper's state (no copy): the fast path the
        env uses every step.
        """
        grid = self._require_grid("labels")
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
        if region is None or region == grid:
            view = self._observed.reshape(grid.shape)
            view.flags.writeable = False
            return view
        return self._sample(self._observed, region, fill=False)

    def close(self) -> None:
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
            self._labels[hit[ok]] = labels[ok]

    def _require_grid(self, what: str) -> VoxelGridSpec:
        if self._grid is None:
            raise RuntimeError(f"OracleMapper.{what}: call reset(scene_grid) first")
        return self._grid

    def _sample(self, values: np.ndarray, region: VoxelGridSpec, fill: object) -> np.ndarray:
        """Nearest-voxel lookup of a flat scene-grid array at ``region``'s voxel centres."""
        flat = flat_voxel_index(self._require_grid("sample"), region.centers().reshape(-1, 3))
        out = np.where(flat >= 0, values[np.maximum(flat, 0)], fill)
        return out.astype(values.dtype).reshape(region.shape)
