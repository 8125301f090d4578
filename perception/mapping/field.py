"""The learned mapper's running occupancy field on the scene grid, updated by the memory's changes.

The splat's per-voxel quantities ``(L, W, S)`` are sums over Gaussians (:mod:`perception.splatting.
fields`, paper sec:gs2occ), so the field of the whole memory can be kept up to date by adding the
Gaussians that appeared and subtracting those that went away - the memory's journal
(:meth:`perception.memory.GaussianMemory.take_changes`): a Gaussian the memory fused or merged is
one that went away and one that appeared. Per step the cost follows the changed Gaussians, not the
memory or the scene:

1. ``fields += splat(appeared) - splat(gone)`` with the ellipsoid cut-off splat
   (:mod:`perception.splatting.ellipsoid`), float32 running sums and a per-voxel count of the pairs
   (exact), marking the voxels reached; a voxel whose count is back to 0 (no Gaussian reaches it)
   is set to exactly 0;
2. the class of every reached voxel is decided again (argmax, or the occupancy threshold), so
   :attr:`OccupancyField.labels` is always the labels of the current memory;
3. the count of memory means per voxel is updated from the same sets (the "holds a mean" part of
   the mapper's observed evidence).

Tolerance against the from-scratch float64 splat of the same memory with the same cut-off
(:func:`~perception.splatting.ellipsoid.ellipsoid_fields`): the same pairs (their geometry is float64,
so a Gaussian reaches the same voxels when it is added and when it is removed), whose values are
summed in float32 in another order. Each update rounds a voxel's sums by ~6e-8 of their size, so
after the n updates that reached it they are off by ~sqrt(n) 6e-8 of the largest sum they held
(the tests check 1e-5 of the largest sum after an episode; the decisions are composed in float32
anyway). The labels equal those of the float64 splat except at near ties (the tests allow none
whose margin exceeds 1e-4). Float32 halves the running field's memory and its per-pair traffic,
measured ~30 % faster than float64 sums (the pair values dominate the mapper's step); the count
keeps an emptied voxel exact, where float32 residues would otherwise reach the size of the
mixture's ``eps``. :meth:`OccupancyField.rebuild` recomputes the sums from a Gaussian set (the
mapper's ``resync``); nothing rebuilds them periodically.
"""

from __future__ import annotations

import logging

import numpy as np
import torch
from torch import Tensor

from gpocc_env.core.grid import VoxelGridSpec
from perception.gaussians.gaussians import Gaussians
from perception.splatting.config import SplatConfig
from perception.splatting.ellipsoid import RUNNING_FIELD_CHANNELS, accumulate_ellipsoid_fields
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
        self._fields = torch.zeros(0, RUNNING_FIELD_CHANNELS, dtype=torch.float32)  # [V, 14] sums + count
        self._touched = torch.zeros(0, dtype=torch.bool)  # [V] scratch: voxels reached this update
        self.labels = np.zeros(0, dtype=np.uint8)  # [V] flat C-order class ids of the current memory
        self.mean_counts = np.zeros(0, dtype=np.int32)  # [V] memory means per voxel
        self.last_pairs = 0  # (Gaussian, voxel) pairs splatted by the last update
        self.last_changed = np.zeros(0, dtype=np.int64)  # [n] flat voxels whose label changed last update

    def reset(self, grid: VoxelGridSpec) -> None:
        """An empty field on ``grid`` (every voxel empty, no mean)."""
        self.grid = grid
        v = grid.num_voxels
        self._fields = torch.zeros(v, RUNNING_FIELD_CHANNELS, dtype=torch.float32)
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
            emptied = reached[self._fields[reached, NUM_FIELD_CHANNELS] == 0]
            self._fields[emptied] = 0.0  # no pair left: exactly empty, no float32 residue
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
        return compose_probabilities(self._clamped(self._fields), grid.shape, self.config.eps)

    @property
    def fields(self) -> Tensor:  # -> [V, 13] float32 (L, W, S), a view (do not modify)
        return self._fields[:, :NUM_FIELD_CHANNELS]

    @property
    def pair_counts(self) -> Tensor:  # -> [V] float32 (exact integers), a view (do not modify)
        """How many (Gaussian, voxel) pairs of the current set reach each voxel."""
        return self._fields[:, NUM_FIELD_CHANNELS]

    # --- internals ------------------------------------------------------------------------------
    def _require_grid(self) -> VoxelGridSpec:
        if self.grid is None:
            raise RuntimeError("OccupancyField: call reset(grid) first")
        return self.grid

    def _decide(self, idx: Tensor) -> np.ndarray:  # [n] flat voxels -> [n] uint8 labels
        sums = self._clamped(self._fields[idx])
        probs = compose_probabilities(sums, (int(idx.numel()), 1, 1), self.config.eps).reshape(-1, 12)
        return labels_from_probabilities(probs, self.occupancy_threshold).to(torch.uint8).numpy()

    @staticmethod
    def _clamped(rows: Tensor) -> Tensor:  # [n, 14] running rows -> [n, 13] float32 sums, a copy
        """The sums of ``rows`` with their signs as a splat's (``L <= 0``, ``W, S >= 0``): a voxel the
        Gaussians reach faintly can keep a float32 residue of the other sign, and ``W + eps`` is a
        denominator."""
        sums = rows[:, :NUM_FIELD_CHANNELS].clone()
        sums[:, 0].clamp_max_(0.0)
        sums[:, 1:].clamp_min_(0.0)
        return sums

    def _count_means(self, g: Gaussians, delta: int) -> None:
        grid = self._require_grid()
        idx, inside = grid.world_to_index(g.means.double().numpy())
        flat = np.ravel_multi_index(idx[inside].T, grid.shape)
        np.add.at(self.mean_counts, flat, delta)
