"""The perception protocol: the five methods any mapper object has (docs/architecture.md §1-2).

The envs drive :class:`~gpocc_env.mappers.base.MapperBase` subclasses, which declare every hook with
its default; an object that only satisfies :class:`Mapper` is wrapped by
:func:`~gpocc_env.mappers.registry.make_mapper` (:class:`~gpocc_env.mappers.base.ProtocolMapper`).
Evaluation code that scores foreign mappers uses :func:`occupancy_labels`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from gpocc_env.core.frame import Frame
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.mappers.base import MapperBase, labels_from_probs

__all__ = ["Frame", "Mapper", "labels_from_probs", "occupancy_labels"]


@runtime_checkable
class Mapper(Protocol):
    """The methods every perception module has (see :class:`~gpocc_env.mappers.base.MapperBase`)."""

    def reset(self, scene_grid: VoxelGridSpec) -> None:
        """Start a new episode whose map lives on ``scene_grid`` (world-aligned)."""
        ...

    def update(self, frames: Sequence[Frame]) -> None:
        """Fuse the synchronised frames of one env step (one per rig camera)."""
        ...

    def occupancy(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """Class probabilities ``[X, Y, Z, 12]`` float32 on ``region`` (default: the scene grid)."""
        ...

    def observed(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z]`` bool: voxels the mapper has evidence for (seen as occupied or free)."""
        ...

    def close(self) -> None:
        """Release resources (threads, caches); the mapper may be reset again afterwards."""
        ...


def occupancy_labels(mapper: Mapper, region: VoxelGridSpec | None = None) -> np.ndarray:
    """``[X, Y, Z]`` uint8 class ids of any mapper object on ``region``.

    A :class:`MapperBase` answers with its :meth:`~MapperBase.labels`; another object with its own
    ``labels(region)`` when it has one, else the argmax of :meth:`Mapper.occupancy`.
    """
    if isinstance(mapper, MapperBase):
        return mapper.labels(region)
    fast = getattr(mapper, "labels", None)
    if callable(fast):
        return fast(region)
    return labels_from_probs(mapper.occupancy(region))
