"""Classes of an unlabelled mesh from its geometry alone: floor, walls, ceiling, and "objects".

- Horizontal faces (``|n_z| > 0.9``; a scan's winding is not trusted, so either side) are binned by
  height (5 cm, weighted by area). The floor is the lowest bin holding at least a quarter of the
  largest bin's area, the ceiling the highest such bin when it is at least 1.5 m above the floor;
  horizontal faces within 10 cm of either take its class.
- Vertical faces (``|n_z| < 0.2``) are grouped by plane: undirected normal direction in 10 degree
  bins and offset along it in 10 cm bins. A plane of at least 1 m^2 that spans at least 85 % of the
  floor-to-ceiling height (1.5 m without a ceiling) is a wall (tall furniture rarely does).
- Everything else is class 11 (objects). The loader warns that the classes are a guess.
"""

from __future__ import annotations

import numpy as np

from gpocc_env.core.classes import ClassId

HORIZONTAL_NZ = 0.9
VERTICAL_NZ = 0.2
HEIGHT_BIN_M = 0.05
STRUCTURE_TOLERANCE_M = 0.10
MIN_STOREY_M = 1.5
ANGLE_BIN_DEG = 10.0
OFFSET_BIN_M = 0.10
MIN_WALL_AREA_M2 = 1.0
WALL_SPAN_FRACTION = 0.85


def _significant_heights(z: np.ndarray, area: np.ndarray) -> np.ndarray:
    """Centres of the 5 cm height bins holding at least a quarter of the largest bin's area (ascending)."""
    lo = float(z.min())
    bins = np.floor((z - lo) / HEIGHT_BIN_M).astype(np.int64)
    weight = np.bincount(bins, weights=area)
    good = np.flatnonzero(weight >= 0.25 * weight.max())
    return lo + (good + 0.5) * HEIGHT_BIN_M


def classify_by_geometry(
    vertices: np.ndarray,  # [V, 3] world, z up, metres
    faces: np.ndarray,  # [F, 3]
) -> tuple[np.ndarray, dict]:
    """``([F] class per face, facts)``: facts hold the floor / ceiling heights found and the wall count."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(cross, axis=1)
    area = 0.5 * norm
    normal = cross / np.maximum(norm, 1e-20)[:, None]
    centre = tri.mean(axis=1)
    classes = np.full(len(tri), int(ClassId.OBJECTS), dtype=np.int64)
    facts: dict = {"floor_z": None, "ceiling_z": None, "walls": 0}
    horizontal = (np.abs(normal[:, 2]) > HORIZONTAL_NZ) & (area > 0)
    floor_z = ceiling_z = None
    if horizontal.any():
        levels = _significant_heights(centre[horizontal, 2], area[horizontal])
        floor_z = float(levels[0])
        if levels[-1] - floor_z >= MIN_STOREY_M:
            ceiling_z = float(levels[-1])
        near_floor = horizontal & (np.abs(centre[:, 2] - floor_z) <= STRUCTURE_TOLERANCE_M)
        classes[near_floor] = int(ClassId.FLOOR)
        if ceiling_z is not None:
            near_ceiling = horizontal & (np.abs(centre[:, 2] - ceiling_z) <= STRUCTURE_TOLERANCE_M)
            classes[near_ceiling] = int(ClassId.CEILING)
        facts.update(floor_z=floor_z, ceiling_z=ceiling_z)
    vertical = np.flatnonzero((np.abs(normal[:, 2]) < VERTICAL_NZ) & (area > 0))
    if len(vertical):
        nxy = normal[vertical, :2]
        angle = np.mod(np.arctan2(nxy[:, 1], nxy[:, 0]), np.pi)  # undirected: n and -n are one plane
        a_bin = np.floor(np.degrees(angle) / ANGLE_BIN_DEG).astype(np.int64) % int(180 / ANGLE_BIN_DEG)
        axis = np.stack([np.cos(angle), np.sin(angle)], axis=1)
        offset = (centre[vertical, :2] * axis).sum(axis=1)
        o_bin = np.floor(offset / OFFSET_BIN_M).astype(np.int64)
        _, group = np.unique(np.stack([a_bin, o_bin], axis=1), axis=0, return_inverse=True)
        group = group.reshape(-1)
        n_groups = int(group.max()) + 1
        g_area = np.bincount(group, weights=area[vertical], minlength=n_groups)
        z = tri[vertical][:, :, 2]
        g_lo = np.full(n_groups, np.inf)
        g_hi = np.full(n_groups, -np.inf)
        np.minimum.at(g_lo, group, z.min(axis=1))
        np.maximum.at(g_hi, group, z.max(axis=1))
        storey = (ceiling_z - floor_z) if (ceiling_z is not None and floor_z is not None) else None
        need = WALL_SPAN_FRACTION * storey if storey is not None else MIN_STOREY_M
        is_wall = (g_area >= MIN_WALL_AREA_M2) & ((g_hi - g_lo) >= need)
        classes[vertical[is_wall[group]]] = int(ClassId.WALL)
        facts["walls"] = int(is_wall.sum())
    return classes, facts


def likely_up_axis(vertices: np.ndarray, faces: np.ndarray) -> int:  # vertices: [V, 3] file frame
    """The file axis (0, 1, 2) most faces' area is perpendicular to: floor and ceiling outweigh any one wall."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(cross, axis=1)
    unit = np.abs(cross) / np.maximum(norm, 1e-20)[:, None]
    aligned = unit > HORIZONTAL_NZ
    return int(np.argmax([(norm * aligned[:, k]).sum() for k in range(3)]))
