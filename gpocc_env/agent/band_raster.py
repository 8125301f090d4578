"""The agent's obstacle raster, vectorised over triangles (no Python loop per triangle).

The same rule as the per-triangle reference in :mod:`gpocc_env.agent.collision`
(:func:`~gpocc_env.agent.collision.obstacle_raster_reference`): every triangle is clipped to the
height band ``[z0, z1]`` (Sutherland-Hodgman, one plane after the other), and a cell is marked when
its centre lies within half a cell diagonal of every edge line of the clipped polygon, on the
inner side for one of the two orientations. Here the clip runs on all triangles at once (polygons
padded to 5 corners), and the half-plane tests on all candidate cells of a chunk of polygons.
"""

from __future__ import annotations

import math

import numpy as np

MAX_CORNERS = 5  # a triangle clipped by two parallel planes has at most 5 corners
_CANDIDATES_PER_CHUNK = 2_000_000


def _clip(poly: np.ndarray, count: np.ndarray, z: float, keep_above: bool) -> tuple[np.ndarray, np.ndarray]:
    """Clip ``[N, M, 3]`` polygons (``count [N]`` corners each) to one side of the plane ``z``.

    Returns ``([N, M + 1, 3] polygons, [N] counts)``; the corners are emitted in the order of the
    scalar Sutherland-Hodgman (each edge ``s -> e``: the crossing, then ``e`` when it is kept).
    """
    n, m = poly.shape[:2]
    out = np.zeros((n, m + 1, 3))
    out_count = np.zeros(n, dtype=np.int64)
    rows = np.arange(n)
    for k in range(m):
        valid = k < count
        prev = np.where(k == 0, count - 1, k - 1)
        e = poly[:, k]
        s = poly[rows, np.maximum(prev, 0)]
        e_in = (e[:, 2] >= z) if keep_above else (e[:, 2] <= z)
        s_in = (s[:, 2] >= z) if keep_above else (s[:, 2] <= z)
        with np.errstate(divide="ignore", invalid="ignore"):  # used only where the edge crosses z
            t = (z - s[:, 2]) / (e[:, 2] - s[:, 2])
            cross = s + t[:, None] * (e - s)
        emit_cross = valid & (e_in != s_in)
        out[rows[emit_cross], out_count[emit_cross]] = cross[emit_cross]
        out_count += emit_cross
        emit_e = valid & e_in
        out[rows[emit_e], out_count[emit_e]] = e[emit_e]
        out_count += emit_e
    return out, out_count


def clip_to_band(tris: np.ndarray, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    """``[N, 3, 3]`` triangles -> ``([N, 5, 3] polygons, [N] corner counts)`` inside ``z0 <= z <= z1``."""
    poly, count = _clip(tris, np.full(len(tris), 3), z0, keep_above=True)
    poly, count = _clip(poly, count, z1, keep_above=False)
    return poly[:, :MAX_CORNERS], count


def mark_polygons(
    obstacles: np.ndarray,  # [NX, NY] bool, written
    poly_xy: np.ndarray,  # [N, M, 2] world xy, padded
    count: np.ndarray,  # [N] corners of each polygon (>= 2)
    origin: np.ndarray,  # [2] world xy of the raster's corner
    cell: float,
) -> None:
    """Mark the cells of every polygon as :func:`~gpocc_env.agent.collision._rasterize_convex_xy` would."""
    if len(poly_xy) == 0:
        return
    tol = 0.5 * math.sqrt(2.0) * cell
    shape = np.asarray(obstacles.shape)
    m = poly_xy.shape[1]
    corner = np.arange(m)[None, :] < count[:, None]
    big = np.where(corner[..., None], poly_xy, np.inf)
    small = np.where(corner[..., None], poly_xy, -np.inf)
    lo = np.maximum(np.floor((big.min(axis=1) - tol - origin) / cell).astype(np.int64), 0)
    hi = np.minimum(np.floor((small.max(axis=1) + tol - origin) / cell).astype(np.int64) + 1, shape)
    ni, nj = np.maximum(hi[:, 0] - lo[:, 0], 0), np.maximum(hi[:, 1] - lo[:, 1], 0)
    cells = ni * nj
    # Edges k -> k + 1 (mod count) of each polygon, with their left unit normals; padding and
    # zero-length edges are skipped (the reference skips edges shorter than 1e-9 m).
    nxt = np.where(np.arange(m)[None, :] + 1 < count[:, None], np.arange(m)[None, :] + 1, 0)
    a = poly_xy
    b = np.take_along_axis(poly_xy, nxt[..., None], axis=1)
    edge = b - a
    length = np.linalg.norm(edge, axis=-1)
    use = corner & (length >= 1e-9)
    normal = np.stack([-edge[..., 1], edge[..., 0]], axis=-1) / np.where(use, length, 1.0)[..., None]
    order = np.flatnonzero(cells > 0)
    if len(order) == 0:
        return
    total = np.cumsum(cells[order])
    cuts = np.searchsorted(
        total, np.arange(1, total[-1] // _CANDIDATES_PER_CHUNK + 2) * _CANDIDATES_PER_CHUNK, "right"
    )
    begin = 0
    for end in np.unique(np.append(cuts, len(order))):
        if end > begin:
            polys = order[begin:end]
            m_used = int(count[polys].max())  # edges past the chunk's largest polygon are all padding
            _mark_chunk(
                obstacles,
                polys,
                lo,
                nj,
                cells,
                a[:, :m_used],
                normal[:, :m_used],
                use[:, :m_used],
                origin,
                cell,
                tol,
            )
            begin = end


def _mark_chunk(obstacles, polys, lo, nj, cells, a, normal, use, origin, cell, tol) -> None:
    """Test the candidate cells of the polygons ``polys`` against all their edges at once."""
    counts = cells[polys]
    owner = np.repeat(polys, counts)
    local = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    ci = lo[owner, 0] + local // nj[owner]
    cj = lo[owner, 1] + local % nj[owner]
    cx = origin[0] + (ci + 0.5) * cell
    cy = origin[1] + (cj + 0.5) * cell
    # signed distance to each edge line, > 0 on its left (the reference's formula, term by term)
    ax, ay = a[owner, :, 0], a[owner, :, 1]
    side = (cx[:, None] - ax) * normal[owner, :, 0] + (cy[:, None] - ay) * normal[owner, :, 1]  # [C, M]
    skip = ~use[owner]
    inside_ccw = np.all((side >= -tol) | skip, axis=1)
    inside_cw = np.all((side <= tol) | skip, axis=1)
    hit = inside_ccw | inside_cw
    obstacles[ci[hit], cj[hit]] = True


def band_obstacles(
    tris: np.ndarray,  # [T, 3, 3] world triangles
    z0: float,
    z1: float,
    obstacles: np.ndarray,  # [NX, NY] bool, written
    origin: np.ndarray,  # [2] world
    cell: float,
) -> None:
    """Mark the cells of the triangles' parts inside the band ``[z0, z1]`` (see the module docstring)."""
    zmin, zmax = tris[..., 2].min(axis=1), tris[..., 2].max(axis=1)
    tris = tris[(zmax >= z0) & (zmin <= z1)]
    if len(tris) == 0:
        return
    poly, count = clip_to_band(tris, z0, z1)
    keep = count >= 2
    mark_polygons(obstacles, poly[keep][..., :2], count[keep], np.asarray(origin, dtype=np.float64), cell)
