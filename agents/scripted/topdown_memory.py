"""An allocentric 2D map the agent builds from the env's egocentric ``map`` and ``pose`` observations.

The env's ``map`` is a window (``S x S`` cells, agent at the centre, heading towards row 0) onto the
mapper's current top-down state; ``pose`` is the agent's ``(x, y, yaw)`` in the episode-start frame.
Each step the window is resampled into a fixed grid of the start frame (inverse mapping: every
grid cell inside the window reads its nearest window cell, so rotations leave no holes). Known
window cells overwrite unknown and free cells (the mapper's state is the newest); occupied cells stay
occupied (see :meth:`TopDownMemory.update`); unknown window cells leave the grid as it was.

Grid cell ``(i, j)`` has its centre at start-frame ``((i - N/2 + 0.5) * cell, (j - N/2 + 0.5) * cell)``.
"""

from __future__ import annotations

import math

import numpy as np

UNKNOWN, FREE, OCCUPIED = 0, 1, 2


class TopDownMemory:
    """Unknown / free / occupied cells of the start frame, plus cells found blocked by collisions.

    Args:
        window: Side ``S`` of the egocentric map, cells.
        cell_m: Cell of the egocentric map (and of this grid), metres.
        size: Side of the allocentric grid, cells (the start pose at its centre).
        agent_radius_m: Cells within this radius of the agent are known free (it stands there).
    """

    def __init__(self, window: int, cell_m: float, size: int = 512, agent_radius_m: float = 0.18) -> None:
        if size < window * 2:
            raise ValueError(f"TopDownMemory: size {size} must be at least twice the window {window}")
        self.window, self.cell, self.size = int(window), float(cell_m), int(size)
        self.agent_radius_m = float(agent_radius_m)
        self.state = np.zeros((size, size), dtype=np.uint8)  # [N, N] UNKNOWN / FREE / OCCUPIED
        self.blocked = np.zeros((size, size), dtype=bool)  # [N, N] found blocked by a collision
        reach = math.ceil(window / math.sqrt(2.0)) + 1  # half-diagonal of the window, cells
        di, dj = np.mgrid[-reach : reach + 1, -reach : reach + 1]
        self._di, self._dj = di.ravel(), dj.ravel()
        self.known_lo = np.array([size, size])  # bounding box of cells ever written
        self.known_hi = np.array([0, 0])

    def reset(self) -> None:
        self.state[:] = UNKNOWN
        self.blocked[:] = False
        self.known_lo[:] = self.size
        self.known_hi[:] = 0

    def cell_of(self, xy: np.ndarray) -> np.ndarray:  # xy: [..., 2] start frame, metres
        """``[..., 2]`` int grid indices of start-frame points."""
        return np.floor(np.asarray(xy) / self.cell).astype(np.int64) + self.size // 2

    def center_of(self, ij: np.ndarray) -> np.ndarray:  # ij: [..., 2] grid indices
        """``[..., 2]`` start-frame centres of grid cells, metres."""
        return (np.asarray(ij, dtype=np.float64) - self.size // 2 + 0.5) * self.cell

    def update(
        self,
        ego_occupied: np.ndarray,  # [S, S] bool, egocentric (row 0 = far ahead, col 0 = far left)
        ego_explored: np.ndarray,  # [S, S] bool, egocentric: observed and free
        pose: np.ndarray,  # [>=3] x, y (m), yaw (rad) in the start frame
    ) -> None:
        """Write one egocentric window at ``pose`` (see the module docstring)."""
        x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
        ci, cj = self.cell_of(np.array([x, y]))
        gi, gj = ci + self._di, cj + self._dj
        inside = (gi >= 0) & (gi < self.size) & (gj >= 0) & (gj < self.size)
        gi, gj = gi[inside], gj[inside]
        centres = self.center_of(np.stack([gi, gj], axis=-1))
        dx, dy = centres[:, 0] - x, centres[:, 1] - y
        c, s = math.cos(yaw), math.sin(yaw)
        ahead, left = c * dx + s * dy, -s * dx + c * dy
        half = self.window / 2.0
        r = np.floor(half - ahead / self.cell).astype(np.int64)
        k = np.floor(half - left / self.cell).astype(np.int64)
        ok = (r >= 0) & (r < self.window) & (k >= 0) & (k < self.window)
        gi, gj, r, k = gi[ok], gj[ok], r[ok], k[ok]
        occ, free = ego_occupied[r, k], ego_explored[r, k]
        # Occupied is sticky: two nearest-cell resamplings (voxels -> ego window -> this grid) make thin
        # walls flicker with the heading, and a flickering wall makes the planner's paths flip.
        free &= self.state[gi, gj] != OCCUPIED
        self.state[gi[free], gj[free]] = FREE
        self.state[gi[occ], gj[occ]] = OCCUPIED
        self._mark_footprint(x, y)
        self.known_lo = np.minimum(self.known_lo, [gi.min(), gj.min()])
        self.known_hi = np.maximum(self.known_hi, [gi.max() + 1, gj.max() + 1])

    def _mark_footprint(self, x: float, y: float) -> None:
        """The agent's own disc is free floor whatever the mapper says (it may not have seen it)."""
        rad = self.agent_radius_m
        lo = self.cell_of(np.array([x - rad, y - rad]))
        hi = self.cell_of(np.array([x + rad, y + rad])) + 1
        ii, jj = np.mgrid[lo[0] : hi[0], lo[1] : hi[1]]
        cen = self.center_of(np.stack([ii, jj], axis=-1))
        inside = np.hypot(cen[..., 0] - x, cen[..., 1] - y) <= rad
        sub = self.state[lo[0] : hi[0], lo[1] : hi[1]]
        sub[inside & (sub != OCCUPIED)] = FREE

    def mark_blocked(self, xy: np.ndarray, radius_m: float) -> None:  # xy: [2] start frame
        """Cells within ``radius_m`` of ``xy`` are obstacles for planning (a move there was blocked)."""
        lo = self.cell_of(np.asarray(xy) - radius_m)
        hi = self.cell_of(np.asarray(xy) + radius_m) + 1
        ii, jj = np.mgrid[lo[0] : hi[0], lo[1] : hi[1]]
        cen = self.center_of(np.stack([ii, jj], axis=-1))
        inside = np.hypot(cen[..., 0] - xy[0], cen[..., 1] - xy[1]) <= radius_m
        self.blocked[lo[0] : hi[0], lo[1] : hi[1]] |= inside

    def crop(self, margin: int = 2) -> tuple[slice, slice]:
        """Slices of the known bounding box grown by ``margin`` cells (planning runs on this crop)."""
        lo = np.maximum(self.known_lo - margin, 0)
        hi = np.minimum(self.known_hi + margin, self.size)
        return slice(int(lo[0]), int(hi[0])), slice(int(lo[1]), int(hi[1]))
