"""The learned mapper's running occupancy field on the scene grid, updated by the memory's changes.

The splat's per-voxel quantities ``(L, W, S)`` are sums over Gaussians (:mod:`perception.splatting.
fields`, paper sec:gs2occ), so the field of the whole memory can be kept up to date by adding the
Gaussians that appeared and subtracting those that went away - the memory's journal
(:meth:`perception.memory.GaussianMemory.take_changes`): a Gaussian the memory fused or merged is
one that went away and one that appeared. Per step the cost follows the changed Gaussians, not the
memory or the scene:

1. ``fields += splat(appeared) - splat(gone)`` with the ellipsoid cut-off splat
   (:mod:`perception.splatting.ellipsoid`), float64 running sums, marking the voxels reached;
2. the class of every reached voxel is decided again (argmax, or the occupancy threshold), so
   :attr:`OccupancyField.labels` is always the labels of the current memory;
3. the count of memory means per voxel is updated from the same sets (the "holds a mean" part of
   the mapper's observed evidence).

Tolerance against the from-scratch splat of the same memory with the same cut-off
(:func:`~perception.splatting.ellipsoid.ellipsoid_fields`): the same per-pair float64 values summed in
another order, and subtracted values cancel to float64 rounding (~1e-16 relative per update; the
tests check the sums to 1e-9 after a whole episode and the labels exactly). :meth:`OccupancyField.
rebuild` recomputes the sums from a Gaussian set (the mapper's ``resync``); the drift of an episode
is far below what any decision sees, so nothing rebuilds them periodically.
"""

from __future__ import annotations

import logging

import numpy as np
import torch
from torch import Tensor

from gpocc_env.core.grid import VoxelGridSpec
from perception.gaussians.gaussians import Gaussians
from perception.splatting.config import SplatConfig
from perception.splatting.ellipsoid import accumulate_ellipsoid_fields
from perception.splatting.fields import (
    NUM_FIELD_CHANNELS,
    check_occupancy_threshold,
    compose_probabilities,
    labels_from_probabilities,
)

logger = logging.getLogger(__name__)


class OccupancyField:
    """Running ``(L, W, S)`` sums, labels and per-voxel mean counts of a Gaussian set on one grid.

    Args:
        config: The splat settings (cut-off ``radius_sigmas``, ``opacity_geometry``, ``eps``).
        occupancy_threshold: The decision rule of :func:`~perception.splatting.fields.
            labels_from_probabilities` (None: argmax).
    """

    def __init__(self, config: SplatConfig, occupancy_threshold: float | None = None) -> None:
        check_occupancy_threshold(occupancy_threshold, "OccupancyField occupancy_threshold")
        self.config = config
        self.occupancy_threshold = occupancy_threshold
        self.grid: VoxelGridSpec | None = None
        self._fields = torch.zeros(0, NUM_FIELD_CHANNELS, dtype=torch.float64)  # [V, 13]
        self._touched = torch.zeros(0, dtype=torch.bool)  # [V] scratch: voxels reached this update
        self.labels = np.zeros(0, dtype=np.uint8)  # [V] flat C-order class ids of the current memory
        self.mean_counts = np.zeros(0, dtype=np.int32)  # [V] memory means per voxel
        self.last_pairs = 0  # (Gaussian, voxel) pairs splatted by the last update
        self.last_changed = np.zeros(0, dtype=np.int64)  # [n] flat voxels whose label changed last update

    def reset(self, grid: VoxelGridSpec) -> None:
        """An empty field on ``grid`` (every voxel empty, no mean)."""
        self.grid = grid
        v = grid.num_voxels
        self._fields = torch.zeros(v, NUM_FIELD_CHANNELS, dtype=torch.float64)
        self._touched = torch.zeros(v, dtype=torch.bool)
        self.labels = np.zeros(v, dtype=np.uint8)
        self.mean_counts = np.zeros(v, dtype=np.int32)
        self.last_pairs = 0
        self.last_changed = np.zeros(0, dtype=np.int64)

    def update(self, gone: Gaussians, appeared: Gaussians) -> np.ndarray:
        """Subtract ``gone``, add ``appeared``; returns the flat voxels whose label changed."""
        grid = self._require_grid()
        self._touched.zero_()
        pairs = 0
        for g, sign in ((gone, -1.0), (appeared, 1.0)):
            if len(g):
                g = g.detach().to("cpu")
                pairs += accumulate_ellipsoid_fields(g, grid, self.config, self._fields, sign, self._touched)
                self._count_means(g, 1 if sign > 0 else -1)
        self.last_pairs = pairs
        reached = torch.nonzero(self._touched).squeeze(-1)
        changed = np.zeros(0, dtype=np.int64)
        if reached.numel():
            new = self._decide(reached)
            idx = reached.numpy()
            diff = self.labels[idx] != new
            changed = idx[diff]
            self.labels[changed] = new[diff]
        self.last_changed = changed
        return changed

    def rebuild(self, g: Gaussians) -> None:
        """Recompute everything from the Gaussian set ``g`` (the whole memory)."""
        grid = self._require_grid()
        self.reset(grid)
        self.update(g[:0], g)

    def probabilities(self) -> Tensor:  # -> [X, Y, Z, 12] float32
        """The 12-way probabilities of every voxel from the running sums."""
        grid = self._require_grid()
        return compose_probabilities(self._fields.float(), grid.shape, self.config.eps)

    @property
    def fields(self) -> Tensor:  # -> [V, 13] float64, a view (do not modify)
        return self._fields

    # --- internals ------------------------------------------------------------------------------
    def _require_grid(self) -> VoxelGridSpec:
        if self.grid is None:
            raise RuntimeError("OccupancyField: call reset(grid) first")
        return self.grid

    def _decide(self, idx: Tensor) -> np.ndarray:  # [n] flat voxels -> [n] uint8 labels
        sums = self._fields[idx].float()
        probs = compose_probabilities(sums, (int(idx.numel()), 1, 1), self.config.eps).reshape(-1, 12)
        return labels_from_probabilities(probs, self.occupancy_threshold).to(torch.uint8).numpy()

    def _count_means(self, g: Gaussians, delta: int) -> None:
        grid = self._require_grid()
        idx, inside = grid.world_to_index(g.means.double().numpy())
        flat = np.ravel_multi_index(idx[inside].T, grid.shape)
        np.add.at(self.mean_counts, flat, delta)
