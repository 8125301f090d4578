"""Walkability check of a furnished room: can an agent of a given radius get between its doors?

A 5 cm raster of the room's interior and its door gaps, minus every footprint grown by the agent's
radius (and the walls' own clearance), split into 4-connected components (``scipy.ndimage.label``).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from gpocc_env.scenes.procedural.layout import Rect

CELL = 0.05  # metres


def _fill(mask: np.ndarray, origin: tuple[float, float], rect: Rect, value: bool) -> None:
    """Set the cells whose centres lie inside ``rect``."""
    i0 = max(int(np.ceil((rect.x0 - origin[0]) / CELL - 0.5)), 0)
    i1 = min(int(np.floor((rect.x1 - origin[0]) / CELL - 0.5)), mask.shape[0] - 1)
    j0 = max(int(np.ceil((rect.y0 - origin[1]) / CELL - 0.5)), 0)
    j1 = min(int(np.floor((rect.y1 - origin[1]) / CELL - 0.5)), mask.shape[1] - 1)
    if i0 <= i1 and j0 <= j1:
        mask[i0 : i1 + 1, j0 : j1 + 1] = value


def room_is_walkable(
    interior: Rect, door_gaps: list[Rect], obstacles: list[Rect], radius: float, min_fraction: float = 0.6
) -> bool:
    """True when all doors reach one component that holds at least ``min_fraction`` of the free floor.

    Args:
        interior: The room's walkable rectangle (inside the walls).
        door_gaps: Floor rectangles of the room's door openings (reaching through the wall).
        obstacles: Furniture footprints in the room.
        radius: Agent radius: every obstacle and wall is grown by it.
        min_fraction: Share of the free cells the doors' component must hold (small pockets behind
            furniture are fine; a room cut in two is not).
    """
    pad = 0.3
    origin = (interior.x0 - pad, interior.y0 - pad)
    shape = (
        int(np.ceil((interior.x1 - interior.x0 + 2 * pad) / CELL)),
        int(np.ceil((interior.y1 - interior.y0 + 2 * pad) / CELL)),
    )
    free = np.zeros(shape, dtype=bool)
    _fill(free, origin, interior.shrunk(radius), True)
    door_cells = []
    for gap in door_gaps:
        along_x = (gap.x1 - gap.x0) > (gap.y1 - gap.y0)
        # Narrow the gap by the radius along the wall, extend it across to meet the shrunk interior.
        if along_x:
            cell = Rect(gap.x0 + radius, gap.y0 - radius, gap.x1 - radius, gap.y1 + radius)
        else:
            cell = Rect(gap.x0 - radius, gap.y0 + radius, gap.x1 + radius, gap.y1 - radius)
        _fill(free, origin, cell, True)
        door_cells.append(cell)
    for ob in obstacles:
        _fill(free, origin, Rect(ob.x0 - radius, ob.y0 - radius, ob.x1 + radius, ob.y1 + radius), False)
    labels, count = ndimage.label(free)
    if count == 0:
        return False
    sizes = np.bincount(labels.ravel())[1:]
    if door_cells:
        door_labels = set()
        for cell in door_cells:
            probe = np.zeros_like(free)
            _fill(probe, origin, cell, True)
            found = np.unique(labels[probe & free])
            if len(found) == 0:
                return False
            door_labels.add(int(found[np.argmax(sizes[found - 1])]))
        if len(door_labels) != 1:
            return False
        main = door_labels.pop()
    else:
        main = int(np.argmax(sizes)) + 1
    return sizes[main - 1] >= min_fraction * free.sum()
