"""Collisions of the cylinder agent with the scene, and navigable start poses.

Once per scene (cached) the mesh triangles that reach into the agent's height band
``[floor + step_height, floor + height]`` are clipped to the band and rasterised, seen from above,
into a 2D obstacle raster of ``collision_cell`` metres; everything outside the scene's navigable
floor polygons is an obstacle too. The Euclidean distance to the nearest obstacle cell then gives
the configuration space of the agent's centre: free where the clearance exceeds the radius.

A move is cut into sub-steps no longer than one cell, so the agent cannot jump over an inflated
obstacle (at least ``2 * radius`` wide). A blocked sub-step slides along the obstacle (Habitat's
default): the motion is projected on the tangent given by the distance field's gradient, then, if
that is blocked too, on whichever world axis is free.
"""

from __future__ import annotations

import logging
import math
import weakref
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from gpocc_env.agent.band_raster import band_obstacles
from gpocc_env.agent.config import AgentConfig
from gpocc_env.agent.nav_cache import nav_get, nav_put, navigation_key
from gpocc_env.core.limits import check_raster_cells
from gpocc_env.scenes.scene import SemanticScene

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class NavigationGrid:
    """The agent's configuration space on a 2D world-aligned raster.

    Attributes:
        origin: ``[2]`` world xy of the raster's minimum corner.
        cell: Cell edge, metres.
        obstacles: ``[NX, NY]`` bool, geometry in the height band or outside the floor.
        clearance: ``[NX, NY]`` float32 distance (metres) from the cell centre to the nearest obstacle cell's edge.
        free: ``[NX, NY]`` bool, cells where the agent's centre may be (clearance >= radius).
        reachable: ``[NX, NY]`` bool, the largest 4-connected component of ``free`` (start poses come from it).
        radius: Agent radius the raster was built for, metres.
    """

    origin: np.ndarray
    cell: float
    obstacles: np.ndarray
    clearance: np.ndarray
    free: np.ndarray
    reachable: np.ndarray
    radius: float

    # --- queries ------------------------------------------------------------------------------
    def cell_of(self, xy: np.ndarray) -> np.ndarray:  # xy: [..., 2] world
        """Integer cell indices ``[..., 2]`` of world points (may lie outside the raster)."""
        return np.floor((np.asarray(xy, dtype=np.float64) - self.origin) / self.cell).astype(np.int64)

    def is_free(self, xy: np.ndarray) -> bool:  # xy: [2] world
        """Whether the agent's centre may stand at ``xy``."""
        i, j = self.cell_of(xy)
        nx, ny = self.free.shape
        return bool(0 <= i < nx and 0 <= j < ny and self.free[i, j])

    def clearance_at(self, xy: np.ndarray) -> float:  # xy: [2] world
        i, j = self.cell_of(xy)
        nx, ny = self.free.shape
        if not (0 <= i < nx and 0 <= j < ny):
            return 0.0
        return float(self.clearance[i, j])

    def _outward_normal(self, xy: np.ndarray) -> np.ndarray:  # xy: [2] world
        """Unit gradient of the clearance at ``xy`` (points away from the nearest obstacle), or zeros."""
        i, j = self.cell_of(xy)
        nx, ny = self.clearance.shape
        i0, i1 = max(i - 1, 0), min(i + 1, nx - 1)
        j0, j1 = max(j - 1, 0), min(j + 1, ny - 1)
        g = np.array(
            [self.clearance[i1, j] - self.clearance[i0, j], self.clearance[i, j1] - self.clearance[i, j0]],
            dtype=np.float64,
        )
        n = float(np.linalg.norm(g))
        return g / n if n > 1e-9 else np.zeros(2)

    # --- motion -------------------------------------------------------------------------------
    def move(self, start: np.ndarray, delta: np.ndarray, sliding: bool = True) -> tuple[np.ndarray, bool]:
        """Move the agent's centre from ``start`` by ``delta`` (world xy, metres).

        Returns:
            ``(end [2] world, collided)``: where the agent ends, and whether any sub-step was blocked.
        """
        pos = np.asarray(start, dtype=np.float64).copy()
        delta = np.asarray(delta, dtype=np.float64)
        length = float(np.linalg.norm(delta))
        if length == 0.0:
            return pos, False
        n_sub = max(1, math.ceil(length / self.cell))
        step = delta / n_sub
        collided = False
        for _ in range(n_sub):
            cand = pos + step
            if self.is_free(cand):
                pos = cand
                continue
            collided = True
            if not sliding:
                break
            moved = self._slide(pos, step)
            if moved is None:
                break
            pos = moved
        return pos, collided

    def _slide(self, pos: np.ndarray, step: np.ndarray) -> np.ndarray | None:
        """The free position reached by sliding ``step`` along the obstacle at ``pos``, or None."""
        normal = self._outward_normal(pos)
        into = float(step @ normal)
        candidates = []
        if into < 0.0:
            candidates.append(step - into * normal)  # the tangential part of the step
        axes = sorted(
            ((abs(step[0]), np.array([step[0], 0.0])), (abs(step[1]), np.array([0.0, step[1]]))),
            key=lambda t: -t[0],
        )
        candidates += [a for mag, a in axes if mag > 1e-12]
        for c in candidates:
            if np.linalg.norm(c) > 1e-9 and self.is_free(pos + c):
                return pos + c
        return None

    # --- start poses --------------------------------------------------------------------------
    def sample_free_xy(self, rng: np.random.Generator, min_clearance: float = 0.0) -> np.ndarray:
        """A random reachable cell centre (world xy) whose clearance is at least ``radius + min_clearance``."""
        ok = self.reachable & (self.clearance >= self.radius + min_clearance)
        cells = np.flatnonzero(ok)
        if len(cells) == 0:
            cells = np.flatnonzero(self.reachable)
        if len(cells) == 0:
            raise RuntimeError("NavigationGrid: the scene has no navigable cell for this agent radius")
        flat = int(cells[rng.integers(len(cells))])
        ij = np.array(np.unravel_index(flat, self.free.shape))
        return self.origin + (ij + 0.5) * self.cell

    @property
    def navigable_area_m2(self) -> float:
        return float(self.reachable.sum()) * self.cell**2


# ---------------------------------------------------------------------------------------------
# Building the raster
# ---------------------------------------------------------------------------------------------
def _clip_polygon_z(poly: np.ndarray, z: float, keep_above: bool) -> np.ndarray:  # poly: [M, 3] world
    """Sutherland-Hodgman clip of a planar polygon against the plane ``z`` (keep one side)."""
    if len(poly) == 0:
        return poly
    out = []
    s = poly[-1]
    for e in poly:
        e_in = (e[2] >= z) if keep_above else (e[2] <= z)
        s_in = (s[2] >= z) if keep_above else (s[2] <= z)
        if e_in:
            if not s_in:
                out.append(_intersect_z(s, e, z))
            out.append(e)
        elif s_in:
            out.append(_intersect_z(s, e, z))
        s = e
    return np.asarray(out, dtype=np.float64).reshape(-1, 3)


def _intersect_z(a: np.ndarray, b: np.ndarray, z: float) -> np.ndarray:
    t = (z - a[2]) / (b[2] - a[2])
    return a + t * (b - a)


def _rasterize_convex_xy(
    obstacles: np.ndarray, poly_xy: np.ndarray, origin: np.ndarray, cell: float
) -> None:  # obstacles: [NX, NY] bool (written), poly_xy: [M, 2] world
    """Mark every cell whose centre lies within half a cell diagonal of the convex polygon ``poly_xy``.

    Degenerate polygons (a vertical wall seen from above is a segment) still mark a band of cells.
    """
    tol = 0.5 * math.sqrt(2.0) * cell
    lo = np.floor((poly_xy.min(axis=0) - tol - origin) / cell).astype(np.int64)
    hi = np.floor((poly_xy.max(axis=0) + tol - origin) / cell).astype(np.int64) + 1
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, obstacles.shape)
    if np.any(hi <= lo):
        return
    ii, jj = np.meshgrid(np.arange(lo[0], hi[0]), np.arange(lo[1], hi[1]), indexing="ij")
    centers = origin + (np.stack([ii, jj], axis=-1) + 0.5) * cell  # [a, b, 2] world
    # Orientation-free half-plane test: inside a convex polygon means on the same side of all edges
    # (within tol); try both orientations so that clockwise and counter-clockwise polygons work.
    inside_ccw = np.ones(ii.shape, dtype=bool)
    inside_cw = np.ones(ii.shape, dtype=bool)
    m = len(poly_xy)
    for k in range(m):
        a, b = poly_xy[k], poly_xy[(k + 1) % m]
        edge = b - a
        length = float(np.linalg.norm(edge))
        if length < 1e-9:
            continue
        normal = np.array([-edge[1], edge[0]]) / length  # left normal
        d = centers - a
        side = d[..., 0] * normal[0] + d[..., 1] * normal[1]  # signed distance, > 0 on the left
        inside_ccw &= side >= -tol
        inside_cw &= side <= tol
    obstacles[lo[0] : hi[0], lo[1] : hi[1]] |= inside_ccw | inside_cw


def _floor_mask(scene: SemanticScene, origin: np.ndarray, shape: tuple[int, int], cell: float) -> np.ndarray:
    ii, jj = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    centers = origin + (np.stack([ii.ravel(), jj.ravel()], axis=-1) + 0.5) * cell
    return scene.contains_xy(centers).reshape(shape)


def _raster_frame(
    scene: SemanticScene, agent: AgentConfig, pad_m: float
) -> tuple[np.ndarray, tuple[int, int]]:
    """``(origin [2] world, shape)`` of the collision raster over the scene's bounds plus ``pad_m``."""
    cell = agent.collision_cell
    bounds = scene.bounds
    origin = np.floor((bounds[0, :2] - pad_m) / cell) * cell
    counts = np.ceil((bounds[1, :2] + pad_m - origin) / cell)
    check_raster_cells(counts.tolist(), cell, "obstacle_raster: the collision raster", "collision_cell")
    return origin, (int(counts[0]), int(counts[1]))


def obstacle_raster(
    scene: SemanticScene, agent: AgentConfig, pad_m: float = 0.5
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rasterise the scene's geometry in the agent's height band (see the module docstring).

    Vectorised over triangles (:func:`gpocc_env.agent.band_raster.band_obstacles`); the same cells as
    :func:`obstacle_raster_reference`.

    Returns:
        ``(obstacles [NX, NY] bool, floor [NX, NY] bool, origin [2] world)``.
    """
    cell = agent.collision_cell
    origin, shape = _raster_frame(scene, agent, pad_m)
    obstacles = np.zeros(shape, dtype=bool)
    z0, z1 = scene.floor_z + agent.step_height, scene.floor_z + agent.height
    for part in scene.parts:
        band_obstacles(np.asarray(part.mesh.triangles, dtype=np.float64), z0, z1, obstacles, origin, cell)
    floor = _floor_mask(scene, origin, shape, cell)
    return obstacles | ~floor, floor, origin


def obstacle_raster_reference(
    scene: SemanticScene, agent: AgentConfig, pad_m: float = 0.5
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Slow reference of :func:`obstacle_raster`: one triangle at a time, clipped and rasterised in Python."""
    cell = agent.collision_cell
    z0 = scene.floor_z + agent.step_height
    z1 = scene.floor_z + agent.height
    bounds = scene.bounds
    origin = np.floor((bounds[0, :2] - pad_m) / cell) * cell
    counts = np.ceil((bounds[1, :2] + pad_m - origin) / cell)
    check_raster_cells(counts.tolist(), cell, "obstacle_raster: the collision raster", "collision_cell")
    shape = tuple(int(s) for s in counts)
    obstacles = np.zeros(shape, dtype=bool)
    for part in scene.parts:
        tris = np.asarray(part.mesh.triangles, dtype=np.float64)  # [T, 3, 3] world
        zmin, zmax = tris[..., 2].min(axis=1), tris[..., 2].max(axis=1)
        for tri in tris[(zmax >= z0) & (zmin <= z1)]:
            poly = _clip_polygon_z(_clip_polygon_z(tri, z0, keep_above=True), z1, keep_above=False)
            if len(poly) >= 2:
                _rasterize_convex_xy(obstacles, poly[:, :2], origin, cell)
    floor = _floor_mask(scene, origin, shape, cell)  # type: ignore[arg-type]
    return obstacles | ~floor, floor, origin


def build_navigation_grid(
    scene: SemanticScene, agent: AgentConfig, disk_cache: bool = False, cache_dir: Path | None = None
) -> NavigationGrid:
    """The agent's configuration space in ``scene`` (not cached in memory; see :func:`navigation_grid`).

    Args:
        scene: The scene.
        agent: The agent's body.
        disk_cache: Read / write the on-disk cache (:mod:`gpocc_env.agent.nav_cache`).
        cache_dir: Its root; default :func:`gpocc_env.voxels.cache.default_cache_dir`.
    """
    cell = agent.collision_cell
    key = ""
    if disk_cache:
        from gpocc_env.voxels.cache import default_cache_dir

        root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        key = navigation_key(scene, agent)
        hit = nav_get(root, key)
        if hit is not None:
            for arr in hit.values():
                arr.setflags(write=False)
            return NavigationGrid(
                hit["origin"],
                cell,
                hit["obstacles"],
                hit["clearance"],
                hit["free"],
                hit["reachable"],
                agent.radius,
            )
    obstacles, _, origin = obstacle_raster(scene, agent)
    # Distance between cell centres minus half a cell: the clearance to the obstacle cell's edge.
    clearance = (ndimage.distance_transform_edt(~obstacles) * cell - 0.5 * cell).astype(np.float32)
    clearance = np.maximum(clearance, 0.0)
    free = clearance >= agent.radius
    labels, n = ndimage.label(free)
    if n == 0:
        reachable = free
    else:
        sizes = np.bincount(labels.ravel())[1:]
        reachable = labels == (int(np.argmax(sizes)) + 1)
    for arr in (origin, obstacles, clearance, free, reachable):
        arr.setflags(write=False)
    if disk_cache:
        arrays = {"origin": origin, "obstacles": obstacles, "clearance": clearance, "free": free}
        nav_put(root, key, {**arrays, "reachable": reachable})
    logger.debug(
        "navigation grid for %s: %s cells, %.1f m^2 reachable",
        scene.name,
        free.shape,
        reachable.sum() * cell**2,
    )
    return NavigationGrid(origin, cell, obstacles, clearance, free, reachable, agent.radius)


_CACHE: dict[tuple[int, AgentConfig], tuple[weakref.ref, NavigationGrid]] = {}


def navigation_grid(scene: SemanticScene, agent: AgentConfig, disk_cache: bool = True) -> NavigationGrid:
    """:func:`build_navigation_grid`, cached per (scene object, agent config) while the scene is alive,
    and on disk (a new process, or a scene loaded again, reads it back)."""
    key = (id(scene), agent)
    hit = _CACHE.get(key)
    if hit is not None and hit[0]() is scene:
        return hit[1]
    grid = build_navigation_grid(scene, agent, disk_cache=disk_cache)
    _CACHE[key] = (weakref.ref(scene), grid)
    # The entry goes when its scene does (not at some later miss): a closed env's rasters are freed.
    weakref.finalize(scene, _CACHE.pop, key, None)
    return grid
