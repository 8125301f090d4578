"""The mapper base class: every hook the envs call on a mapper, with its default (docs/architecture.md §2).

A mapper turns the posed frames an agent sees into semantic occupancy on a world grid. The oracle
mapper, the surround mappers of the driving env and the learned GPOcc++ mapper (registered by the
perception package, :mod:`gpocc_env.mappers.registry`) derive from :class:`MapperBase`, so the envs
call every hook directly and never probe a mapper for optional methods. An object that only has
the five methods of :class:`~gpocc_env.mappers.protocol.Mapper` is wrapped in
:class:`ProtocolMapper`, which gives it the defaults.

Per episode: ``reset(scene_grid)`` once, then ``update(frames)`` once per env step with the frames
of every camera of the rig taken at that step (batched, synchronised), and ``occupancy(region)`` /
``labels(region)`` / ``observed(region)`` whenever the env needs the map (observations, rewards,
metrics). Per scene, before the episode's ``reset``: ``attach_ground_truth`` and the trace hand-off
(``shared_trace_labels`` then ``use_trace``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from gpocc_env.core.frame import Frame
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.voxels.trace import RayCastConfig, TraceLabelSource, VoxelTrace


def labels_from_probs(probs: np.ndarray) -> np.ndarray:  # probs: [..., C]
    """Argmax class ids (uint8) of a ``[..., C]`` probability array."""
    return np.argmax(probs, axis=-1).astype(np.uint8)


class MapperBase(ABC):
    """What the envs need from a perception module: four methods to write, the other hooks defaulted."""

    @property
    def needs_labels(self) -> bool:
        """Whether frames must carry the rendered label image (default False: the env skips that pass)."""
        return False

    # --- to implement -------------------------------------------------------------------------
    @abstractmethod
    def reset(self, scene_grid: VoxelGridSpec) -> None:
        """Start a new episode whose map lives on ``scene_grid`` (world-aligned)."""

    @abstractmethod
    def update(self, frames: Sequence[Frame]) -> None:
        """Fuse the synchronised frames of one env step (one per rig camera)."""

    @abstractmethod
    def occupancy(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """Class probabilities ``[X, Y, Z, C]`` float32 on ``region`` (default: the scene grid).

        Channel 0 is empty; rows sum to 1. Voxels the mapper knows nothing about are empty with
        probability 1 (use :meth:`observed` to tell them apart).
        """

    @abstractmethod
    def observed(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z]`` bool: voxels the mapper has evidence for (seen as occupied or free)."""

    # --- hooks with defaults ------------------------------------------------------------------
    def labels(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z]`` uint8 class ids on ``region``; default: the argmax of :meth:`occupancy`.

        Mappers with a cheaper way (a view of their state, a calibrated threshold) override it.
        """
        return labels_from_probs(self.occupancy(region))

    def columns(self, band: slice) -> tuple[np.ndarray, np.ndarray] | None:
        """``(occupied [X, Y], observed [X, Y])`` bool on the scene grid, or None (default).

        ``occupied``: a voxel of the column within the layers ``band`` has a class; ``observed``:
        some voxel of the column was observed. None: the env projects :meth:`labels` /
        :meth:`observed` itself (the top-down ``map`` observation).
        """
        return None

    def attach_ground_truth(self, grid: VoxelGridSpec, labels: np.ndarray) -> None:  # labels: [X, Y, Z] uint8
        """Receive the scene's voxel ground truth (the env calls it per scene); default: ignore it.

        Only an oracle may use it; a learned mapper must not.
        """
        return None

    def shared_trace_labels(self, raycast: RayCastConfig) -> TraceLabelSource | None:
        """Whether the mapper's map is the env's frame trace (:mod:`gpocc_env.voxels.trace`).

        Args:
            raycast: How the env traces its frames.

        Returns:
            The label source the env's trace must record for this mapper, which then reads its map
            from the trace handed to :meth:`use_trace` and ignores :meth:`update`; or None
            (default): the mapper builds its map from the frames itself.
        """
        return None

    def use_trace(self, trace: VoxelTrace | None) -> None:
        """Receive the env's frame trace for the next episodes (after :meth:`shared_trace_labels`
        gave a label source), or None: no trace to share (the scene changed, the env closed)."""
        return None

    def close(self) -> None:
        """Release resources (threads, caches); the mapper may be reset again afterwards."""
        return None


class ProtocolMapper(MapperBase):
    """A :class:`MapperBase` around an object with the five protocol methods (the other hooks defaulted).

    Its own ``labels(region)`` and ``needs_labels`` are used when it has them.

    Args:
        inner: The object (``reset``, ``update``, ``occupancy``, ``observed``, ``close``).
    """

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self._needs_labels = bool(getattr(inner, "needs_labels", False))
        labels = getattr(inner, "labels", None)
        self._labels = labels if callable(labels) else None

    @property
    def needs_labels(self) -> bool:
        return self._needs_labels

    def reset(self, scene_grid: VoxelGridSpec) -> None:
        self.inner.reset(scene_grid)

    def update(self, frames: Sequence[Frame]) -> None:
        self.inner.update(frames)

    def occupancy(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        return self.inner.occupancy(region)

    def observed(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        return self.inner.observed(region)

    def labels(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        return self._labels(region) if self._labels is not None else super().labels(region)

    def close(self) -> None:
        self.inner.close()
