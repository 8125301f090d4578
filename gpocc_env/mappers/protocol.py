"""The perception protocol: how the env talks to a mapper (docs/architecture.md §1-2).

A mapper turns the posed frames an agent sees into semantic occupancy on a world grid. The oracle
mapper (back-projected rendered depth and labels) and the learned GPOcc++ mapper (perception
package) implement the same protocol, so the env never knows which one it drives.

Per episode: ``reset(scene_grid)`` once, then ``update(frames)`` once per env step with the frames
of every camera of the rig taken at that step (batched, synchronised), and ``occupancy(region)``
whenever the env needs the map (observations, rewards, metrics).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from gpocc_env.core.camera import CameraIntrinsics
from gpocc_env.core.grid import VoxelGridSpec


@dataclass(frozen=True)
class Frame:
    """One posed camera frame.

    Attributes:
        rgb: ``[H, W, 3]`` uint8.
        depth: ``[H, W]`` float32 z-depth, metres, 0 = no hit.
        intrinsics: The camera's pinhole intrinsics (pixels).
        cam_to_world: ``[4, 4]`` OpenCV camera-to-world pose (world: z up, metres).
        labels: ``[H, W]`` uint8 class ids of the rendered surface (ground truth; only the oracle
            mapper may read it), or None.
        camera_index: Which camera of the rig took the frame (0 for a single camera).
        timestep: Env step at which the frame was taken (0 after reset).
        traced_by: The env's GL voxel trace (:mod:`gpocc_env.render.voxel_trace`) when it already traced
            this frame right after drawing it; consumers bound to that trace skip the frame. None: not traced.
    """

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: CameraIntrinsics
    cam_to_world: np.ndarray
    labels: np.ndarray | None = None
    camera_index: int = 0
    timestep: int = 0
    traced_by: object | None = None


@runtime_checkable
class Mapper(Protocol):
    """What the env needs from a perception module."""

    def reset(self, scene_grid: VoxelGridSpec) -> None:
        """Start a new episode whose map lives on ``scene_grid`` (world-aligned)."""
        ...

    def update(self, frames: Sequence[Frame]) -> None:
        """Fuse the synchronised frames of one env step (one per rig camera)."""
        ...

    def occupancy(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """Class probabilities ``[X, Y, Z, 12]`` float32 on ``region`` (default: the scene grid).

        Channel 0 is empty; rows sum to 1. Voxels the mapper knows nothing about are empty with
        probability 1 (use :meth:`observed` to tell them apart).
        """
        ...

    def observed(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z]`` bool: voxels the mapper has evidence for (seen as occupied or free)."""
        ...

    def close(self) -> None:
        """Release resources (threads, caches); the mapper may be reset again afterwards."""
        ...


def labels_from_probs(probs: np.ndarray) -> np.ndarray:  # probs: [..., 12]
    """Argmax class ids (uint8) of a ``[..., 12]`` probability array."""
    return np.argmax(probs, axis=-1).astype(np.uint8)


def occupancy_labels(mapper: Mapper, region: VoxelGridSpec | None = None) -> np.ndarray:
    """``[X, Y, Z]`` uint8 class ids of ``mapper`` on ``region``.

    Uses the mapper's optional ``labels(region)`` method when it has one (the oracle's is a view of its
    state, no ``[X, Y, Z, 12]`` array is built), else the argmax of :meth:`Mapper.occupancy`.
    """
    fast = getattr(mapper, "labels", None)
    if callable(fast):
        return fast(region)
    return labels_from_probs(mapper.occupancy(region))
