"""Grid planning for the frontier explorer: inflation, frontiers, BFS distances and paths.

All arrays are 2D ``[I, J]`` grids of one map; moves are 8-connected with unit cost per move, so
distances are in moves (a Chebyshev-like path length). :func:`bfs_distances` is a wavefront over
whole arrays (one dilation per ring); :func:`bfs_distances_reference` is the slow queue version the
tests compare it with.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from scipy import ndimage

UNREACHED = -1
_EIGHT = np.ones((3, 3), dtype=bool)
_FOUR = ndimage.generate_binary_structure(2, 1)
_STEPS = [(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0)]


def disk(radius_cells: int) -> np.ndarray:
    """``[2r+1, 2r+1]`` bool disc of radius ``r`` cells."""
    r = int(radius_cells)
    ii, jj = np.mgrid[-r : r + 1, -r : r + 1]
    return ii * ii + jj * jj <= r * r


def inflate(obstacles: np.ndarray, radius_cells: int) -> np.ndarray:  # obstacles: [I, J] bool
    """``[I, J]`` bool: cells within ``radius_cells`` of an obstacle (the agent's centre cannot go there)."""
    if radius_cells <= 0:
        return obstacles.copy()
    return ndimage.binary_dilation(obstacles, structure=disk(radius_cells))


def frontier_cells(free: np.ndarray, unknown: np.ndarray) -> np.ndarray:  # both [I, J] bool
    """``[I, J]`` bool: free cells with an unknown 4-neighbour (Yamauchi 1997)."""
    return free & ndimage.binary_dilation(unknown, structure=_FOUR)


def _dilate_box(mask: np.ndarray) -> np.ndarray:  # mask: [I, J] bool
    """3x3 box dilation by separable shifted ORs (several times faster than ``ndimage`` on small grids)."""
    rows = mask.copy()
    rows[1:] |= mask[:-1]
    rows[:-1] |= mask[1:]
    out = rows.copy()
    out[:, 1:] |= rows[:, :-1]
    out[:, :-1] |= rows[:, 1:]
    return out


def bfs_distances(
    traversable: np.ndarray,  # [I, J] bool
    start: tuple[int, int],
    stop_at: np.ndarray | None = None,  # [I, J] bool
    stop_min_moves: int = 0,
) -> np.ndarray:
    """``[I, J]`` int32 moves from ``start`` over traversable cells (8-connected), ``UNREACHED`` elsewhere.

    The start cell counts as traversable. With ``stop_at`` the wavefront stops after the first ring
    (at least ``stop_min_moves`` from the start) that reaches a ``stop_at`` cell: every cell at most
    that far has its exact distance, farther cells stay ``UNREACHED``.
    """
    dist = np.full(traversable.shape, UNREACHED, dtype=np.int32)
    passable = traversable.copy()
    passable[start] = True
    reached = np.zeros_like(passable)
    reached[start] = True
    dist[start] = 0
    ring, d = reached.copy(), 0
    while ring.any():
        d += 1
        grown = _dilate_box(ring) & passable & ~reached
        dist[grown] = d
        reached |= grown
        ring = grown
        if stop_at is not None and d >= stop_min_moves and (grown & stop_at).any():
            break
    return dist


def bfs_distances_reference(traversable: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Queue-based BFS with the same contract as :func:`bfs_distances` (slow; for tests)."""
    n_i, n_j = traversable.shape
    dist = np.full(traversable.shape, UNREACHED, dtype=np.int32)
    dist[start] = 0
    queue = deque([start])
    while queue:
        i, j = queue.popleft()
        for di, dj in _STEPS:
            a, b = i + di, j + dj
            if 0 <= a < n_i and 0 <= b < n_j and traversable[a, b] and dist[a, b] == UNREACHED:
                dist[a, b] = dist[i, j] + 1
                queue.append((a, b))
    return dist


def path_to(dist: np.ndarray, goal: tuple[int, int]) -> list[tuple[int, int]]:  # dist: [I, J] int32
    """Cells from the start (distance 0) to ``goal``, following decreasing distance.

    Among the neighbours one move closer, straight moves are preferred over diagonal ones.

    Raises:
        ValueError: ``goal`` is unreached.
    """
    if dist[goal] == UNREACHED:
        raise ValueError(f"path_to: goal {goal} is not reachable")
    n_i, n_j = dist.shape
    order = sorted(_STEPS, key=lambda s: abs(s[0]) + abs(s[1]))
    path = [goal]
    cur = goal
    while dist[cur] > 0:
        for di, dj in order:
            a, b = cur[0] + di, cur[1] + dj
            if 0 <= a < n_i and 0 <= b < n_j and dist[a, b] == dist[cur] - 1:
                cur = (a, b)
                break
        path.append(cur)
    return path[::-1]


def nearest_frontier(
    dist: np.ndarray,  # [I, J] int32 BFS distances
    frontiers: np.ndarray,  # [I, J] bool candidate goal cells
    min_cluster: int = 1,
    min_distance: int = 0,
) -> tuple[int, int] | None:
    """The reachable frontier cell with the fewest moves, among clusters of at least ``min_cluster`` cells.

    Cells closer than ``min_distance`` moves are skipped unless nothing else is left.
    """
    labels, n = ndimage.label(frontiers, structure=_EIGHT)
    if n == 0:
        return None
    sizes = np.bincount(labels.ravel())
    keep = frontiers & (sizes[labels] >= min_cluster) & (dist != UNREACHED)
    if not keep.any():
        return None
    far = keep & (dist >= min_distance)
    cand = far if far.any() else keep
    d = np.where(cand, dist, np.iinfo(np.int32).max)
    flat = int(np.argmin(d))
    return int(flat // d.shape[1]), int(flat % d.shape[1])


def keep_clusters(cells: np.ndarray, min_cluster: int) -> np.ndarray:  # cells: [I, J] bool
    """``[I, J]`` bool: the cells of 8-connected clusters with at least ``min_cluster`` cells."""
    if min_cluster <= 1:
        return cells.copy()
    labels, n = ndimage.label(cells, structure=_EIGHT)
    if n == 0:
        return cells.copy()
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return sizes[labels] >= min_cluster
