"""Top-down "occupied in the height band" raster of the Gaussian memory, updated by the memory's changes.

``occupied[x, y]`` is True when some voxel ``(x, y, k)``, ``k`` in the band, of the scene grid has a
class: the argmax of the memory splatted on it (paper sec:gs2occ) is not 0 (empty), or, with an
``occupancy_threshold``, its occupancy exceeds it. That is what
``np.any(labels(scene)[:, :, band] > 0, axis=2)`` gives, without splatting the whole 3D scene grid
every step.

The splat's per-voxel fields ``(L, W, S)`` are sums over Gaussians (:mod:`perception.splatting.fields`),
so they can be kept up to date by adding the contributions of the Gaussians that appeared since the
last refresh and subtracting those of the Gaussians that went away; a Gaussian the memory fused
(moved, re-weighted) is one that went away and one that appeared. Per refresh
(:meth:`BandColumns.refresh`):

1. Keep the Gaussians whose cut-off cube (the splat's ``ceil(m max(s) / voxel)`` plus one voxel of
   slack) reaches the band's layers.
2. Diff them against those of the last refresh, exactly: rows are matched by their float32 bits
   (grouped by a hash, every match checked on all 22 parameters; identical rows pair up one to one).
3. ``fields += splat(appeared) - splat(gone)`` (float64 running sums; the splat runs on the scene
   grid's lowest layers up to the band's top, so the grid coordinates are bit-identical to the
   whole-grid splat), then compose the band's layers and decide their labels, in the xy box the changed
   Gaussians' cubes reach (the other columns' sums did not change).

The sums are rebuilt from scratch when most Gaussians changed, on another grid or band, and every
``rebuild_every`` refreshes (so float rounding cannot build up over an episode).

Tolerance against the whole-grid splat: the same per-pair contributions (same grid coordinates,
same cut-off cubes, up to float32 rounding) summed in another order, so the field sums agree to
float32 rounding (the tests check 1e-5) and an occupied bit can differ only in a column where the
best class and "empty" (with a threshold: the occupancy and the threshold) are within that of each
other. The tests check exact equality of the rasters on random models.
"""

from __future__ import annotations

import logging

import numpy as np
import torch
from torch import Tensor

from gpocc_env.core.grid import VoxelGridSpec
from perception.gaussians.gaussians import NUM_SEMANTIC_CLASSES, Gaussians
from perception.splatting.config import SplatConfig
from perception.splatting.fields import (
    NUM_FIELD_CHANNELS,
    check_occupancy_threshold,
    compose_probabilities,
    labels_from_probabilities,
)
from perception.splatting.splat import gaussians_to_occupancy, splat_fields

logger = logging.getLogger(__name__)

_NUM_PARAMS = 11 + NUM_SEMANTIC_CLASSES  # means 3, scales 3, rotations 4, opacity 1, semantics 11


def cube_voxel_ranges(
    g: Gaussians, grid: VoxelGridSpec, config: SplatConfig
) -> tuple[Tensor, Tensor]:  # -> ([N, 3] int64 lo, [N, 3] int64 hi), inclusive voxel indices of grid
    """The voxel index box each Gaussian's cut-off cube can touch on ``grid`` (one voxel of slack).

    Same radius as the splat (:func:`perception.splatting.splat.build_plan`), computed in float64 so
    the box contains the splat's float32 cube whatever the rounding.
    """
    origin = torch.tensor(grid.origin.copy(), dtype=torch.float64, device=g.means.device)
    rotation = torch.tensor(grid.rotation.copy(), dtype=torch.float64, device=g.means.device)
    u = ((g.means.double() - origin) @ rotation) / grid.voxel_size  # [N, 3] grid coordinates
    base = torch.floor(u).long()
    radius = torch.ceil(config.radius_sigmas * g.scales.double().amax(-1) / grid.voxel_size).long()
    reach = (radius.clamp_min(1) + 1).unsqueeze(-1)  # [N, 1]
    return base - reach, base + reach


def gaussians_near(g: Gaussians, grid: VoxelGridSpec, config: SplatConfig) -> Gaussians:
    """The Gaussians whose cut-off cube can touch ``grid`` (a superset of those the splat keeps)."""
    lo, hi = cube_voxel_ranges(g, grid, config)
    dims = torch.tensor(grid.shape, device=lo.device)
    return g[((hi >= 0) & (lo < dims)).all(-1)]


def occupied_columns_reference(
    g: Gaussians,
    grid: VoxelGridSpec,  # the scene grid
    band: slice,  # z-layers, step 1
    config: SplatConfig,
    occupancy_threshold: float | None = None,
) -> np.ndarray:  # -> [X, Y] bool
    """Splat on the whole 3D grid, then project the band (slow; the definition the tests compare with)."""
    labels = labels_from_probabilities(gaussians_to_occupancy(g, grid, config), occupancy_threshold)
    return (labels[:, :, band] > 0).any(dim=-1).cpu().numpy()


def _to_rows(g: Gaussians) -> Tensor:  # -> [N, 22] float32
    return torch.cat([g.means, g.scales, g.rotations, g.opacities.unsqueeze(-1), g.semantics], dim=-1).float()


def _from_rows(rows: Tensor) -> Gaussians:  # rows: [N, 22] float32
    return Gaussians(
        rows[:, 0:3].contiguous(),
        rows[:, 3:6].contiguous(),
        rows[:, 6:10].contiguous(),
        rows[:, 10].contiguous(),
        rows[:, 11:].contiguous(),
    )


def diff_rows(
    old_bits: Tensor,  # [M, 22] int32, sorted by old_hash
    old_hash: Tensor,  # [M] int64, ascending
    new_bits: Tensor,  # [N, 22] int32, sorted by new_hash
    new_hash: Tensor,  # [N] int64, ascending
) -> tuple[Tensor, Tensor]:  # -> ([M] bool gone, [N] bool appeared)
    """The multiset difference of two sets of rows, exact (a hash only groups the candidates).

    The ``r``-th new row of a hash value is paired with the ``r``-th old row of that value and the
    pair counts as the same Gaussian only when all its bits agree; unpaired rows are gone (old) or
    appeared (new). Identical rows therefore pair up one to one, and a hash collision only costs a
    needless subtract + add.
    """
    appeared = torch.ones(len(new_hash), dtype=torch.bool, device=new_hash.device)
    gone = torch.ones(len(old_hash), dtype=torch.bool, device=old_hash.device)
    if len(old_hash) == 0 or len(new_hash) == 0:
        return gone, appeared
    rank = torch.arange(len(new_hash), device=new_hash.device) - torch.searchsorted(new_hash, new_hash)
    cand = torch.searchsorted(old_hash, new_hash) + rank
    ok = cand < len(old_hash)
    cand = cand.clamp_max(len(old_hash) - 1)
    same = ok & (old_hash[cand] == new_hash) & (old_bits[cand] == new_bits).all(-1)
    appeared[same] = False
    gone[cand[same]] = False
    return gone, appeared


class BandColumns:
    """Incremental ``[X, Y]`` occupied raster of a Gaussian set within a band of z-layers.

    Args:
        config: The splat settings the mapper's occupancy uses.
        rebuild_every: Refreshes between rebuilds of the running sums from scratch.
        occupancy_threshold: The decision rule of :func:`~perception.splatting.fields.
            labels_from_probabilities` (None: argmax), as the mapper's labels use it.
        rebuild_fraction: Rebuild instead when this fraction of the Gaussians changed.
    """

    def __init__(
        self,
        config: SplatConfig,
        rebuild_every: int = 64,
        occupancy_threshold: float | None = None,
        rebuild_fraction: float = 0.5,
    ) -> None:
        if rebuild_every < 1 or not 0.0 < rebuild_fraction <= 1.0:
            raise ValueError(
                f"BandColumns: rebuild_every must be >= 1 and rebuild_fraction in (0, 1], got "
                f"{rebuild_every}, {rebuild_fraction}"
            )
        check_occupancy_threshold(occupancy_threshold, "BandColumns occupancy_threshold")
        self.config = config
        self.occupancy_threshold = occupancy_threshold
        self.rebuild_every = int(rebuild_every)
        self.rebuild_fraction = float(rebuild_fraction)
        gen = torch.Generator().manual_seed(0x6C0C)
        self._hash_weights = torch.randint(1, 1 << 26, (_NUM_PARAMS,), generator=gen, dtype=torch.int64)
        self.reset()

    def reset(self) -> None:
        """Forget the running sums (the next refresh rebuilds them)."""
        self._key: tuple[VoxelGridSpec, int, int] | None = None
        self._fields = torch.zeros(0, NUM_FIELD_CHANNELS, dtype=torch.float64)  # [X * Y * Zb, 13]
        self._bits = torch.zeros(0, _NUM_PARAMS, dtype=torch.int32)  # [M, 22] sorted by _hash
        self._hash = torch.zeros(0, dtype=torch.int64)  # [M]
        self._occupied = np.zeros((0, 0), dtype=bool)  # [X, Y] the band's occupied columns
        self._since_rebuild = 0
        self.last_splatted = 0  # Gaussians splatted by the last refresh (added + subtracted)

    def refresh(
        self,
        g: Gaussians,  # the memory's Gaussians, world frame
        grid: VoxelGridSpec,  # the scene grid
        band: slice,  # z-layers of grid, step 1, 0 <= start < stop <= Z
    ) -> np.ndarray:  # -> [X, Y] bool
        """Bring the sums up to date with ``g`` and return the band's occupied columns."""
        X, Y, Z = grid.shape
        start, stop = band.start, band.stop
        if band.step not in (None, 1) or start is None or stop is None or not 0 <= start < stop <= Z:
            raise ValueError(
                f"BandColumns.refresh: band must be slice(start, stop) with 0 <= start < stop <= {Z}, "
                f"got {band!r}"
            )
        below_top = grid.crop(np.array([0, 0, 0]), np.array([X, Y, stop]))  # same origin: same coordinates
        near = gaussians_near(g, grid.crop(np.array([0, 0, start]), np.array([X, Y, stop])), self.config)
        bits, hashes = self._sorted_rows(near)
        key = (grid, start, stop)
        gone, appeared = diff_rows(self._bits.to(bits.device), self._hash.to(bits.device), bits, hashes)
        changes = int(gone.sum()) + int(appeared.sum())
        rebuild = (
            self._key != key
            or self._since_rebuild >= self.rebuild_every
            or changes > self.rebuild_fraction * max(len(hashes), 1)
        )
        if rebuild:
            self._fields = self._splat(bits, below_top, start)
            self._key, self._since_rebuild, self.last_splatted = key, 0, len(bits)
            self._occupied = np.zeros((X, Y), dtype=bool)
            box = (0, X, 0, Y)
        else:
            old_bits = self._bits.to(bits.device)
            if appeared.any():
                self._fields += self._splat(bits[appeared], below_top, start)
            if gone.any():
                self._fields -= self._splat(old_bits[gone], below_top, start)
            self._since_rebuild += 1
            self.last_splatted = changes
            box = self._changed_box(torch.cat([bits[appeared], old_bits[gone]]), grid)
        self._bits, self._hash = bits, hashes
        x0, x1, y0, y1 = box
        if x1 > x0 and y1 > y0:  # only the columns some changed Gaussian reaches can change
            fields = self._fields.view(X, Y, stop - start, NUM_FIELD_CHANNELS)[x0:x1, y0:y1]
            shape = (x1 - x0, y1 - y0, stop - start)
            probs = compose_probabilities(
                fields.reshape(-1, NUM_FIELD_CHANNELS).float(), shape, self.config.eps
            )
            labels = labels_from_probabilities(probs, self.occupancy_threshold)
            self._occupied[x0:x1, y0:y1] = (labels > 0).any(dim=-1).cpu().numpy()
        logger.debug("band columns: %d Gaussians splatted (rebuild %s)", self.last_splatted, rebuild)
        return self._occupied.copy()

    def _changed_box(
        self, bits: Tensor, grid: VoxelGridSpec
    ) -> tuple[int, int, int, int]:  # bits: [n, 22] int32 -> (x0, x1, y0, y1), half-open, clipped
        """The xy voxel box the cubes of the given Gaussians reach (empty when there are none)."""
        if len(bits) == 0:
            return 0, 0, 0, 0
        lo, hi = cube_voxel_ranges(_from_rows(bits.view(torch.float32)), grid, self.config)
        lo, hi = lo.amin(0).tolist(), hi.amax(0).tolist()
        X, Y, _ = grid.shape
        return max(lo[0], 0), min(hi[0] + 1, X), max(lo[1], 0), min(hi[1] + 1, Y)

    def _sorted_rows(self, g: Gaussians) -> tuple[Tensor, Tensor]:  # -> ([M, 22] int32, [M] int64)
        """The Gaussians' float32 bits, sorted by a hash of them, and the hashes."""
        bits = _to_rows(g).contiguous().view(torch.int32)
        hashes = ((bits.long() & 0xFFFFFFFF) * self._hash_weights.to(bits.device)).sum(-1)  # < 2^63
        hashes, order = torch.sort(hashes)
        return bits[order], hashes

    def _splat(
        self, bits: Tensor, below_top: VoxelGridSpec, start: int
    ) -> Tensor:  # bits: [n, 22] int32 -> [X * Y * Zb, 13] float64, the band's layers
        """The field sums of the Gaussians (given as bits) on the band's layers."""
        X, Y, top = below_top.shape
        if len(bits) == 0:
            return torch.zeros(
                X * Y * (top - start), NUM_FIELD_CHANNELS, dtype=torch.float64, device=bits.device
            )
        fields = splat_fields(_from_rows(bits.view(torch.float32)), below_top, self.config)
        return (
            fields.view(X, Y, top, NUM_FIELD_CHANNELS)[:, :, start:].reshape(-1, NUM_FIELD_CHANNELS).double()
        )
