"""The incremental, training-free Gaussian memory of GPOcc (paper sec:online), in the world frame.

Per frame (its Gaussians already transformed to the world frame with the camera pose):

1. Neighbour search: every (memory i, new j) pair with ``|mu_i - mu_j| <= epsilon`` through a
   spatial hash (:mod:`perception.memory.neighbours`); each memory Gaussian keeps its
   ``max_neighbours`` nearest new neighbours ``N(i)``.
2. Fusion: each memory Gaussian with neighbours is updated by the paper's confidence-weighted
   average (:func:`perception.memory.fusion.fuse_into_memory`).
3. Insertion: new Gaussians assigned to no memory neighbourhood are inserted. A new Gaussian may
   be in the neighbourhoods of several memory Gaussians: as in the paper's equation (written per
   memory Gaussian), it contributes to each of them, and it is not inserted. A new Gaussian within
   ``epsilon`` of a memory Gaussian but not among that one's ``max_neighbours`` nearest is
   "not assigned" and is inserted.
4. Bounded mode only: the per-cell budget (:mod:`perception.memory.budget`).

Cell indices: two :class:`~perception.memory.cell_hash.CellHash` (search cells of ``2 epsilon``
and budget cells), the reference, work anywhere. In the bounded mode, :meth:`GaussianMemory.reset`
with ``cell_box`` puts the budget cells of a box in a dense table instead
(:mod:`perception.memory.cell_table`), which serves the neighbour search too; the frames' means
must then lie inside the box. Both give the same memory up to the order of exact ties.

The cost of an update grows with the frame's Gaussians (and the memory Gaussians near them), not
with the memory's size: storage grows by doubling, the hashes are updated incrementally, and dead
slots are compacted only when they outnumber the live ones (amortised).

With ``track_changes=True`` the memory keeps a journal of its net changes (the store's, see
:mod:`perception.memory.store`), read by :meth:`GaussianMemory.take_changes`: what a reader
derived from the memory can be updated from the Gaussians that went away and those that appeared.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from gpocc_env.core.grid import VoxelGridSpec
from perception.gaussians.gaussians import Gaussians
from perception.memory.budget import plan_budget_merges, plan_table_merges
from perception.memory.cell_hash import CellHash
from perception.memory.cell_table import DenseCellTable
from perception.memory.config import DEFAULT_MEMORY_CONFIG, MemoryConfig
from perception.memory.fusion import fuse_into_memory, merge_by_moments
from perception.memory.neighbours import nearest_k_per_group, radius_pairs, search_cell_keys
from perception.memory.store import GaussianStore
from perception.splatting.config import DEFAULT_SPLAT_CONFIG, SplatConfig
from perception.splatting.splat import gaussians_to_occupancy

logger = logging.getLogger(__name__)

_MIN_COMPACT = 4096  # dead slots tolerated before a compaction is considered


@dataclass(frozen=True)
class UpdateStats:
    """What one :meth:`GaussianMemory.update` did.

    Attributes:
        num_new: Gaussians in the frame.
        num_pairs: (memory, new) neighbour pairs used by the fusion (after the nearest-k limit).
        num_fused: Memory Gaussians updated by the fusion.
        num_inserted: New Gaussians inserted.
        num_budget_merged: Gaussians merged away by the bounded mode's budget.
        memory_size: Gaussians in the memory after the update.
        seconds: Wall time of the update.
    """

    num_new: int
    num_pairs: int
    num_fused: int
    num_inserted: int
    num_budget_merged: int
    memory_size: int
    seconds: float


class GaussianMemory:
    """Global Gaussian memory fused frame by frame (world frame, training-free)."""

    def __init__(
        self,
        config: MemoryConfig = DEFAULT_MEMORY_CONFIG,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
        track_changes: bool = False,
    ) -> None:
        if not isinstance(config, MemoryConfig):
            raise TypeError(f"GaussianMemory expects a MemoryConfig, got {type(config).__name__}")
        self.config = config
        self.device = torch.device(device)
        self.dtype = dtype
        # cells of 2 epsilon: an epsilon ball touches at most 2 per axis (neighbours.py)
        self._search_cell = 2.0 * config.merge_radius
        self._store = GaussianStore(self.device, dtype, track_changes=track_changes)
        self._search = CellHash(self.device)
        self._budget = CellHash(self.device) if config.mode == "bounded" else None
        self._cell_origin = torch.zeros(3, dtype=torch.float64, device=self.device)
        self._table: DenseCellTable | None = None  # the dense twin of both hashes (reset's cell_box)

    # --- state -----------------------------------------------------------------------------------
    def reset(
        self, cell_origin: Sequence[float] | None = None, cell_box: Sequence[int] | None = None
    ) -> None:
        """Forget every Gaussian (a new episode).

        Args:
            cell_origin: World point the budget cells are aligned to (bounded mode), e.g. the scene
                grid's origin, so that the cells are the grid's voxels and the budget bounds the
                Gaussians per voxel; None: the world origin.
            cell_box: Bounded mode: ``(nx, ny, nz)`` budget cells from ``cell_origin`` held in a
                dense table (module docstring); every frame's means must then lie in that box.
                None: the cell hashes, anywhere.
        """
        origin = [0.0, 0.0, 0.0] if cell_origin is None else [float(v) for v in cell_origin]
        if len(origin) != 3 or not all(math.isfinite(v) for v in origin):
            raise ValueError(
                f"GaussianMemory.reset: cell_origin must be 3 finite numbers, got {cell_origin!r}"
            )
        self._cell_origin = torch.tensor(origin, dtype=torch.float64, device=self.device)
        self._store.clear()
        self._search.clear()
        if self._budget is not None:
            self._budget.clear()
        self._table = None
        if cell_box is not None:
            box = tuple(int(n) for n in cell_box)
            if self._budget is None or len(box) != 3 or min(box) < 1:
                raise ValueError(
                    "GaussianMemory.reset: cell_box needs the bounded mode and 3 positive cell counts, "
                    f"got {cell_box!r} in mode {self.config.mode!r}"
                )
            if not self.config.cell_size >= self._search_cell:
                raise ValueError(
                    f"GaussianMemory.reset: cell_box needs cell_size >= 2 merge_radius, got "
                    f"{self.config.cell_size} and {self.config.merge_radius}"
                )
            self._table = DenseCellTable(
                self._cell_origin, self.config.cell_size, box, self.config.cell_budget, self.device
            )

    def __len__(self) -> int:
        return self._store.num_alive

    @property
    def gaussians(self) -> Gaussians:
        """All memory Gaussians (world frame), a copy."""
        return self._store.read(self._store.alive_indices())

    @property
    def means(self) -> Tensor:  # -> [N, 3] world, in the order of :attr:`gaussians`
        """The memory Gaussians' means alone, a copy (cheaper than :attr:`gaussians` when only they are needed)."""
        return self._store.means(self._store.alive_indices())

    def in_cell_box(self, means: Tensor) -> Tensor:  # [N, 3] world -> [N] bool
        """Which means :meth:`update` accepts: those inside the dense cell box (all without one)."""
        if self._table is None:
            return torch.ones(means.shape[0], dtype=torch.bool, device=means.device)
        return self._table.cells_of(means.to(self.device))[1].to(means.device)

    def take_changes(self) -> tuple[Gaussians, Gaussians]:
        """``(gone, appeared)``: the Gaussians' old values that changed or went away, and the current
        values of those that changed or appeared, since the last call (needs ``track_changes=True``)."""
        return self._store.take_changes()

    # --- update ------------------------------------------------------------------------------------
    def update(self, frame_gaussians: Gaussians) -> UpdateStats:
        """Fuse one frame's Gaussians (world frame) into the memory (sec:online).

        Args:
            frame_gaussians: The frame's Gaussians, already in the world frame (use
                ``Gaussians.transform(cam_to_world)``) and pruned; gradients are not tracked.

        Returns:
            What the update did (:class:`UpdateStats`).
        """
        t0 = time.perf_counter()
        if not isinstance(frame_gaussians, Gaussians):
            raise TypeError(f"GaussianMemory.update expects Gaussians, got {type(frame_gaussians).__name__}")
        new = frame_gaussians.validate().detach().to(device=self.device, dtype=self.dtype)
        cfg, table = self.config, self._table
        with torch.no_grad():
            if table is not None:
                new_cells = self._cells_in_table(table, new.means)
                point, member = table.ball_candidates(new.means, cfg.merge_radius)
                dist = (self._store.means(member) - new.means[point]).norm(dim=-1)
                close = dist <= cfg.merge_radius
                mem_idx, new_idx, dist = member[close], point[close], dist[close]
            else:
                mem_idx, new_idx, dist = radius_pairs(
                    new.means, self._store.means, self._search, cfg.merge_radius, self._search_cell
                )
            keep = nearest_k_per_group(mem_idx, dist, cfg.max_neighbours)
            mem_idx, new_idx = mem_idx[keep], new_idx[keep]
            fused_slots, target = torch.unique(mem_idx, return_inverse=True)
            fused_cells = torch.empty(0, dtype=torch.long, device=self.device)  # table path: their cells
            if fused_slots.numel():
                fused = fuse_into_memory(self._store.read(fused_slots), new[new_idx], target, cfg.gamma)
                self._store.write(fused_slots, fused)
                if table is not None:  # a fused mean may move to another cell: it comes in again
                    table.remove(fused_slots)
                    fused_cells = table.cells_of(fused.means)[0]
                else:
                    self._rehash(fused_slots, fused.means)
            assigned = torch.zeros(len(new), dtype=torch.bool, device=self.device)
            assigned[new_idx] = True
            inserted = new[~assigned]
            slots = self._store.append(inserted)
            merged = 0
            if table is not None:
                incoming = torch.cat([fused_slots, slots])
                merged = self._enforce_table_budget(
                    table, incoming, torch.cat([fused_cells, new_cells[~assigned]])
                )
            else:
                self._rehash(slots, inserted.means)
                if self._budget is not None:
                    touched = torch.cat([self._budget.key_of(fused_slots), self._budget.key_of(slots)])
                    merged = self._enforce_budget(touched)
            self._maybe_compact()
        stats = UpdateStats(
            num_new=len(new),
            num_pairs=int(mem_idx.numel()),
            num_fused=int(fused_slots.numel()),
            num_inserted=len(inserted),
            num_budget_merged=merged,
            memory_size=len(self),
            seconds=time.perf_counter() - t0,
        )
        logger.debug("memory update: %s", stats)
        return stats

    @staticmethod
    def _cells_in_table(table: DenseCellTable, means: Tensor) -> Tensor:  # [N, 3] world -> [N] flat cells
        cells, inside = table.cells_of(means)
        if not bool(inside.all()):
            raise ValueError(
                f"GaussianMemory.update: {int((~inside).sum())} of {len(means)} means lie outside the "
                f"dense cell box {table.shape} (reset's cell_box); cull them first"
            )
        return cells

    def _enforce_table_budget(self, table: DenseCellTable, incoming: Tensor, cells: Tensor) -> int:
        """Bounded mode on the dense table: :meth:`_enforce_budget` for the slots that came in."""
        if incoming.numel() == 0:
            return 0
        absorbed, into, touched, rows = plan_table_merges(
            table, incoming, cells, self._store.means, self._strength
        )
        if absorbed.numel():
            keep_slots, local = torch.unique(into, return_inverse=True)
            merged = merge_by_moments(self._store.read(keep_slots), self._store.read(absorbed), local)
            self._store.write(keep_slots, merged)
            self._store.remove(absorbed)
        table.set_rows(touched, rows)  # a merged mean stays in its cell (cell_table.py)
        return int(absorbed.numel())

    def drop(self, mask: Tensor) -> int:
        """Remove the Gaussians where ``mask`` is set; returns how many.

        Args:
            mask: ``[len(self)]`` bool over the Gaussians in the order of :attr:`gaussians`.
        """
        slots = self._store.alive_indices()
        if mask.shape != slots.shape or mask.dtype != torch.bool:
            raise ValueError(
                f"GaussianMemory.drop: mask must be [{len(slots)}] bool (one per Gaussian), got "
                f"{list(mask.shape)} {mask.dtype}"
            )
        gone = slots[mask.to(slots.device)]
        if gone.numel():
            self._store.remove(gone)
            if self._table is not None:
                self._table.remove(gone)
            else:
                self._search.remove(gone)
                if self._budget is not None:
                    self._budget.remove(gone)
            self._maybe_compact()
        return int(gone.numel())

    def _rehash(self, slots: Tensor, means: Tensor) -> None:
        """(Re)insert slots whose means are new or moved into the hashes."""
        self._search.insert(slots, search_cell_keys(means, self._search_cell))
        if self._budget is not None:
            self._budget.insert(
                slots, search_cell_keys(means.double() - self._cell_origin, self.config.cell_size)
            )

    def _enforce_budget(self, touched_keys: Tensor) -> int:
        """Bounded mode: merge the weakest Gaussians of over-budget cells (budget.py)."""
        assert self._budget is not None
        absorbed, target = plan_budget_merges(
            self._budget,
            touched_keys,
            self._store.means,
            self._strength,
            self.config.cell_budget,
        )
        if absorbed.numel() == 0:
            return 0
        keep_slots, local = torch.unique(target, return_inverse=True)
        merged = merge_by_moments(self._store.read(keep_slots), self._store.read(absorbed), local)
        self._store.write(keep_slots, merged)
        self._store.remove(absorbed)
        self._search.remove(absorbed)
        self._budget.remove(absorbed)
        self._rehash(keep_slots, merged.means)
        return int(absorbed.numel())

    def _strength(self, slots: Tensor) -> Tensor:  # [n] -> [n]
        """Which Gaussians a full budget cell keeps: top-1 confidence x opacity (higher is kept)."""
        g = self._store.read(slots)
        return g.confidence() * g.opacities

    def _maybe_compact(self) -> None:
        """Squeeze dead slots once they outnumber live ones (amortised O(1) per removal)."""
        if self._store.num_dead <= max(_MIN_COMPACT, self._store.num_alive):
            return
        old_of_new = self._store.compact()
        if self._table is not None:
            self._table.renumber(old_of_new)
            return
        slots = torch.arange(self._store.size, device=self.device)
        means = self._store.means(slots)
        self._search.clear()
        if self._budget is not None:
            self._budget.clear()
        self._rehash(slots, means)

    # --- query -------------------------------------------------------------------------------------
    def crop(self, grid: VoxelGridSpec, config: SplatConfig = DEFAULT_SPLAT_CONFIG) -> Gaussians:
        """The memory Gaussians that can touch ``grid`` (their cut-off cube overlaps it)."""
        slots = self._store.alive_indices()
        g = self._store.read(slots)
        if len(g) == 0:
            return g
        origin = torch.tensor(grid.origin.copy(), dtype=self.dtype, device=self.device)
        rotation = torch.tensor(grid.rotation.copy(), dtype=self.dtype, device=self.device)
        u = ((g.means - origin) @ rotation) / grid.voxel_size
        # the splat's cube radius in voxels, plus one voxel for the mean's position in its voxel
        margin = (torch.ceil(config.radius_sigmas * g.scales.amax(-1) / grid.voxel_size) + 1).unsqueeze(-1)
        dims = torch.tensor(grid.shape, dtype=self.dtype, device=self.device)
        inside = ((u + margin >= 0) & (u - margin < dims)).all(dim=-1)
        return g[inside]

    def occupancy(self, grid: VoxelGridSpec, config: SplatConfig = DEFAULT_SPLAT_CONFIG) -> Tensor:
        """``[X, Y, Z, 12]`` occupancy probabilities of the memory on any grid (scene grid or a
        sub-region); the memory is cropped to the grid's neighbourhood before splatting."""
        with torch.no_grad():
            return gaussians_to_occupancy(self.crop(grid, config), grid, config)
