"""A dense table of the bounded memory's budget cells over a box: the fast twin of the cell hashes.

When the budget cells are the voxels of a known box (the learned mapper's scene grid grown by a
margin, :class:`~perception.mapping.gpocc_mapper.GPOccMapper`), every cell has a row of
``budget`` member slots in one ``[C, budget]`` tensor. After each update no cell holds more than
``budget`` Gaussians (:mod:`perception.memory.budget`), so the rows hold the whole memory, and

- the budget reads a touched cell's members as one row (no hash probing, no list walk), and
- the neighbour search of sec:online reads the rows of the at most 8 cells an ``epsilon`` ball
  touches (a cell of edge ``>= 2 epsilon``, as the search hash's): at most ``8 budget`` candidates
  per new Gaussian, each tested against ``epsilon``.

The reference is the pair of :class:`~perception.memory.cell_hash.CellHash` (search cells of
``2 epsilon`` and budget cells); the memory's tests compare the two paths on the same frames. The
cost of an update follows the frame's Gaussians; the table itself is ``C budget`` int32
(~22 MB for a 6 x 12 x 4 m box of 0.08 m cells at 4 per cell).

A mean must lie inside the box (:meth:`DenseCellTable.cells_of` tells which do); the memory
rejects a frame with means outside. A merged mean is a convex combination of means in one cell, so
it stays in that cell; a fused one is a convex combination of means in the box, so it stays in
the box.
"""

from __future__ import annotations

import torch
from torch import Tensor

from perception.memory.neighbours import ball_cells

_EMPTY = -1


class DenseCellTable:
    """Rows of at most ``budget`` member slots for the cells of a box (C-order flat cell index).

    Args:
        origin: ``[3]`` world position of the box's first corner, metres.
        cell: Edge of a cell, metres.
        shape: Cells of the box along x, y, z.
        budget: Members a row holds.
        device: Where the table lives.
    """

    def __init__(
        self,
        origin: Tensor,  # [3] float64 world
        cell: float,
        shape: tuple[int, int, int],
        budget: int,
        device: torch.device | str = "cpu",
    ) -> None:
        if len(shape) != 3 or min(shape) < 1:
            raise ValueError(f"DenseCellTable: shape must be 3 positive cell counts, got {shape}")
        self.device = torch.device(device)
        self.origin = origin.to(device=self.device, dtype=torch.float64)
        self.cell = float(cell)
        self.shape = tuple(int(s) for s in shape)
        self.budget = int(budget)
        self._dims = torch.tensor(self.shape, device=self.device)
        self._strides = torch.tensor([self.shape[1] * self.shape[2], self.shape[2], 1], device=self.device)
        self.rows = torch.full((self.num_cells, self.budget), _EMPTY, dtype=torch.int32, device=self.device)
        self._slot_cell = torch.full((0,), _EMPTY, dtype=torch.long, device=self.device)  # [slots]
        self._slot_pos = torch.full((0,), _EMPTY, dtype=torch.long, device=self.device)  # [slots]

    @property
    def num_cells(self) -> int:
        return self.shape[0] * self.shape[1] * self.shape[2]

    def clear(self) -> None:
        """No member anywhere."""
        self.rows.fill_(_EMPTY)
        self._slot_cell.fill_(_EMPTY)
        self._slot_pos.fill_(_EMPTY)

    # --- cells -------------------------------------------------------------------------------------
    def _coords(self, points: Tensor) -> Tensor:  # [N, 3] world -> [N, 3] int64 cell coordinates
        return torch.floor((points.double() - self.origin) / self.cell).long()

    def cells_of(self, points: Tensor) -> tuple[Tensor, Tensor]:  # [N, 3] world -> [N] flat, [N] bool
        """Flat cell index of each point and whether it lies in the box (index 0 where it does not)."""
        c = self._coords(points)
        inside = ((c >= 0) & (c < self._dims)).all(-1)
        return torch.where(inside, (c * self._strides).sum(-1), torch.zeros_like(c[:, 0])), inside

    def ball_candidates(self, points: Tensor, radius: float) -> tuple[Tensor, Tensor]:
        """The members of the cells (at most 8, cells of edge ``>= 2 radius``) each ball touches.

        Returns:
            ``(point_index [P], member [P])``: one row per (point, member of a touched cell).
        """
        point, cells = ball_cells(points, radius, self.cell, self.origin)
        on_box = ((cells >= 0) & (cells < self._dims)).all(-1)  # cells off the box hold no member
        point, cells = point[on_box], cells[on_box]
        members = self.rows[(cells * self._strides).sum(-1)]  # [Q, budget]
        valid = members >= 0
        return point.unsqueeze(1).expand(-1, self.budget)[valid], members[valid].long()

    # --- members -----------------------------------------------------------------------------------
    def _ensure_slots(self, n: int) -> None:
        if n <= self._slot_cell.numel():
            return
        grow = max(n, 2 * self._slot_cell.numel(), 1024) - self._slot_cell.numel()
        pad = torch.full((grow,), _EMPTY, dtype=torch.long, device=self.device)
        self._slot_cell = torch.cat([self._slot_cell, pad])
        self._slot_pos = torch.cat([self._slot_pos, pad.clone()])

    def members(self, cells: Tensor) -> Tensor:  # [T] flat cells -> [T, budget] int64 slots (-1: none)
        return self.rows[cells].long()

    def cell_of_slot(self, slots: Tensor) -> Tensor:  # [n] -> [n] flat cell (-1: not in the table)
        self._ensure_slots(int(slots.max()) + 1 if slots.numel() else 0)
        return self._slot_cell[slots]

    def remove(self, slots: Tensor) -> None:
        """Take ``slots`` out of their rows (absent ones are ignored)."""
        if slots.numel() == 0:
            return
        self._ensure_slots(int(slots.max()) + 1)
        cell = self._slot_cell[slots]
        present = cell >= 0
        slots, cell = slots[present], cell[present]
        self.rows[cell, self._slot_pos[slots]] = _EMPTY
        self._slot_cell[slots] = _EMPTY
        self._slot_pos[slots] = _EMPTY

    def set_rows(self, cells: Tensor, row_members: Tensor) -> None:
        """Replace the rows of ``cells [T]`` (distinct) by ``row_members [T, budget]`` (-1: none).

        The slots previously in these rows and not in ``row_members`` leave the table.
        """
        old = self.rows[cells].long()
        old = old[old >= 0]
        self._slot_cell[old] = _EMPTY
        self._slot_pos[old] = _EMPTY
        self.rows[cells] = row_members.to(torch.int32)
        present = row_members >= 0
        slots = row_members[present]
        self._ensure_slots(int(slots.max()) + 1 if slots.numel() else 0)
        self._slot_cell[slots] = cells.unsqueeze(1).expand_as(row_members)[present]
        self._slot_pos[slots] = torch.arange(self.budget, device=self.device).expand_as(row_members)[present]

    def renumber(self, old_of_new: Tensor) -> None:
        """After the store's compaction: slot ``old_of_new[i]`` is now slot ``i``."""
        size = max(int(old_of_new.max()) + 1 if old_of_new.numel() else 0, self._slot_cell.numel())
        new_of_old = torch.full((size,), _EMPTY, dtype=torch.long, device=self.device)
        new_of_old[old_of_new] = torch.arange(old_of_new.numel(), device=self.device)
        present = self.rows >= 0
        self.rows[present] = new_of_old[self.rows[present].long()].to(torch.int32)
        self._ensure_slots(size)
        cell, pos = self._slot_cell[old_of_new].clone(), self._slot_pos[old_of_new].clone()
        self._slot_cell.fill_(_EMPTY)
        self._slot_pos.fill_(_EMPTY)
        self._slot_cell[: old_of_new.numel()] = cell
        self._slot_pos[: old_of_new.numel()] = pos
