"""Radius neighbours between a frame's Gaussians and the memory, through the cell hash.

The search hash uses cells of edge ``2 epsilon``: the ball of radius ``epsilon`` around a point
spans at most two cells per axis, so 8 cell lookups per new Gaussian find every memory Gaussian
within ``epsilon`` (sec:online's neighbourhood ``N(G_i)``).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from perception.memory.cell_hash import CellHash, cell_keys


def search_cell_keys(points: Tensor, cell: float) -> Tensor:  # [N, 3] world -> [N] int64
    """Cell key of each point for cells of edge ``cell``."""
    return cell_keys(torch.floor(points.double() / cell).long())


def ball_cells(
    points: Tensor,  # [N, 3] world
    radius: float,
    cell: float,
    origin: Tensor | None = None,  # [3] float64 world corner of cell (0, 0, 0); None: the world origin
) -> tuple[Tensor, Tensor]:
    """The (at most 8) cells of edge ``cell >= 2 radius`` that the balls touch.

    Returns:
        ``(point_index [Q], cells [Q, 3] int64)``: one row per distinct (point, cell).
    """
    p = points.double() if origin is None else points.double() - origin
    lo = torch.floor((p - radius) / cell).long()
    hi = torch.floor((p + radius) / cell).long()
    corners = torch.tensor(
        [[(c >> 2) & 1, (c >> 1) & 1, c & 1] for c in range(8)], dtype=torch.bool, device=points.device
    )
    cells = torch.where(corners.unsqueeze(0), hi.unsqueeze(1), lo.unsqueeze(1))  # [N, 8, 3]
    # A corner that picks "hi" on an axis where hi == lo repeats another corner: drop it.
    distinct = ~(corners.unsqueeze(0) & (hi == lo).unsqueeze(1)).any(dim=-1)  # [N, 8]
    point_index = torch.arange(points.shape[0], device=points.device).unsqueeze(1).expand(-1, 8)[distinct]
    return point_index, cells[distinct]


def ball_cell_keys(points: Tensor, radius: float, cell: float) -> tuple[Tensor, Tensor]:
    """Keys of the (at most 8) cells of edge ``cell >= 2 radius`` that the balls touch.

    Returns:
        ``(point_index [Q], key [Q])``: one row per distinct (point, cell).
    """
    point_index, cells = ball_cells(points, radius, cell)
    return point_index, cell_keys(cells)


def radius_pairs(
    new_means: Tensor,  # [N, 3] world
    memory_means_of: Callable[[Tensor], Tensor],  # member indices [P] -> [P, 3] world means
    search: CellHash,
    radius: float,
    cell: float,
) -> tuple[Tensor, Tensor, Tensor]:
    """All (memory, new) pairs with means at most ``radius`` apart.

    Returns:
        ``(memory_index [P], new_index [P], distance [P])``.
    """
    point_index, keys = ball_cell_keys(new_means, radius, cell)
    q, member = search.query(keys)
    new_index = point_index[q]
    dist = (memory_means_of(member) - new_means[new_index]).norm(dim=-1)
    close = dist <= radius
    return member[close], new_index[close], dist[close]


def nearest_k_per_group(group: Tensor, dist: Tensor, k: int) -> Tensor:  # [P], [P] -> [P] bool
    """Mask of the ``k`` smallest ``dist`` within each ``group`` (ties broken by position)."""
    if group.numel() == 0:
        return torch.zeros(0, dtype=torch.bool, device=group.device)
    order = torch.argsort(dist, stable=True)
    order = order[torch.argsort(group[order], stable=True)]  # by group, then distance
    g_sorted = group[order]
    start = torch.ones_like(g_sorted, dtype=torch.bool)
    start[1:] = g_sorted[1:] != g_sorted[:-1]
    positions = torch.arange(g_sorted.numel(), device=group.device)
    group_start = torch.cummax(torch.where(start, positions, torch.zeros_like(positions)), dim=0).values
    keep = torch.zeros_like(group, dtype=torch.bool)
    keep[order] = (positions - group_start) < k
    return keep
