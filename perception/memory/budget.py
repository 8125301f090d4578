"""The bounded mode's per-cell budget: which memory Gaussians to merge, and into which.

Beyond the paper (its stated limitation: the memory grows with every frame). After the paper's
fusion and insertion, every budget cell (edge ``cell_size``) touched by the frame holds at most
``cell_budget`` Gaussians: the strongest (top-1 confidence x opacity) are kept and each of the
others is merged into its nearest kept Gaussian of the same cell (moment matching, see
:func:`perception.memory.fusion.merge_by_moments`). A merged mean is a convex combination of means
in the cell, so it stays in the cell: after an update no touched cell is over budget, and the
memory holds at most ``cell_budget`` Gaussians per occupied cell, i.e. it is proportional to the
observed (occupied) volume.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from perception.memory.cell_hash import CellHash
from perception.memory.cell_table import DenseCellTable


def _rank_in_cells(
    cell_index: Tensor,  # [n] cell of each member
    member: Tensor,  # [n] slots
    strength: Tensor,  # [n] higher is kept
) -> tuple[Tensor, Tensor, Tensor]:  # -> ([n] cell, [n] member, [n] rank), sorted by cell, strongest first
    """The members ordered by cell and, within a cell, by strength; each one's rank in its cell."""
    order = torch.argsort(-strength, stable=True)
    order = order[torch.argsort(cell_index[order], stable=True)]  # by cell, strongest first
    cell_sorted, member_sorted = cell_index[order], member[order]
    start = torch.ones_like(cell_sorted, dtype=torch.bool)
    start[1:] = cell_sorted[1:] != cell_sorted[:-1]
    positions = torch.arange(cell_sorted.numel(), device=cell_sorted.device)
    rank = positions - torch.cummax(torch.where(start, positions, torch.zeros_like(positions)), 0).values
    return cell_sorted, member_sorted, rank


def _nearest_kept(
    candidates: Tensor,  # [A, budget] the kept members of each absorbed one's cell
    absorbed: Tensor,  # [A] slots
    means_of: Callable[[Tensor], Tensor],
) -> Tensor:  # -> [A] the nearest candidate of each
    budget = candidates.shape[1]
    dist = (means_of(candidates.reshape(-1)).view(-1, budget, 3) - means_of(absorbed).unsqueeze(1)).norm(
        dim=-1
    )
    return candidates.gather(1, dist.argmin(dim=1, keepdim=True)).squeeze(1)


def plan_budget_merges(
    cells: CellHash,
    touched_keys: Tensor,  # [T] int64 keys of the budget cells the frame touched
    means_of: Callable[[Tensor], Tensor],  # [n] slots -> [n, 3] means
    strength_of: Callable[[Tensor], Tensor],  # [n] slots -> [n] strength (higher is kept)
    budget: int,
) -> tuple[Tensor, Tensor]:
    """Excess Gaussians of over-budget cells and the kept Gaussian each one merges into.

    Returns:
        ``(absorbed [A], target [A])`` memory slots.
    """
    empty = torch.empty(0, dtype=torch.long, device=touched_keys.device)
    if touched_keys.numel() == 0:
        return empty, empty
    cell_index, member = cells.query(torch.unique(touched_keys))
    counts = torch.bincount(cell_index)
    over = counts[cell_index] > budget
    cell_index, member = cell_index[over], member[over]
    if member.numel() == 0:
        return empty, empty
    cell_sorted, member_sorted, rank = _rank_in_cells(cell_index, member, strength_of(member))
    kept = rank < budget
    # Each over-budget cell has exactly `budget` kept members: a dense [cells, budget] table.
    _, local_cell = torch.unique(cell_sorted, return_inverse=True)
    table = torch.empty(int(local_cell.max()) + 1, budget, dtype=torch.long, device=member.device)
    table[local_cell[kept], rank[kept]] = member_sorted[kept]
    absorbed = member_sorted[~kept]
    return absorbed, _nearest_kept(table[local_cell[~kept]], absorbed, means_of)


def plan_table_merges(
    table: DenseCellTable,
    incoming: Tensor,  # [n] distinct slots that entered or moved into a cell this update (not in the table)
    incoming_cells: Tensor,  # [n] their flat cells
    means_of: Callable[[Tensor], Tensor],  # [n] slots -> [n, 3] means
    strength_of: Callable[[Tensor], Tensor],  # [n] slots -> [n] strength (higher is kept)
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """:func:`plan_budget_merges` on the dense table: the same rule, and the rows after it.

    The members of a touched cell are its row (at most ``budget``, from the last update) and the
    incoming slots of that cell; the strongest ``budget`` are kept (all when there are fewer) and
    each other one merges into its nearest kept member of the cell.

    Returns:
        ``(absorbed [A], target [A], cells [T], rows [T, budget])``: the merges, and the touched
        cells with their kept members (strongest first, -1 padded) for
        :meth:`~perception.memory.cell_table.DenseCellTable.set_rows`.
    """
    budget = table.budget
    cells, inverse = torch.unique(incoming_cells, return_inverse=True)
    existing = table.members(cells)  # [T, budget]
    valid = existing >= 0
    member = torch.cat([existing[valid], incoming])
    cell_index = torch.cat(
        [torch.arange(cells.numel(), device=cells.device).unsqueeze(1).expand_as(existing)[valid], inverse]
    )
    cell_sorted, member_sorted, rank = _rank_in_cells(cell_index, member, strength_of(member))
    kept = rank < budget
    rows = torch.full((cells.numel(), budget), -1, dtype=torch.long, device=cells.device)
    rows[cell_sorted[kept], rank[kept]] = member_sorted[kept]
    absorbed = member_sorted[~kept]
    if absorbed.numel() == 0:
        return absorbed, absorbed, cells, rows
    # an over-budget cell is full: its row holds `budget` kept members
    return absorbed, _nearest_kept(rows[cell_sorted[~kept]], absorbed, means_of), cells, rows
