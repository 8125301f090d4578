"""Voxelization of one triangle mesh on a world-aligned grid: surfaces and filled solids.

- Surface (:func:`surface_voxels`): the voxels a triangle overlaps, exactly (separating-axis
  triangle-box test), on candidates found by sampling the triangle on a barycentric lattice of at
  most one voxel spacing and taking the 27-neighbourhood of the sampled voxels; a triangle whose
  bounding box spans at most :data:`SMALL_BOX_VOXELS` voxels (a scan's) takes that box instead.
- Solid (:func:`filled_voxels`): voxels whose centre is inside the mesh, by ray parity along +z
  through each column of voxel centres (exact for watertight meshes), plus the surface voxels.

Both work on the crop of the grid around the mesh and return flat indices into the full grid.
Points that fall exactly on a voxel face (a floor at z = 0 on a grid with a face there) go to the
voxel above / right of it (:data:`FACE_EPS`), so a plane on a face boundary is one layer, not two.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator

import numpy as np
import trimesh

from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.core.limits import MAX_TRIANGLE_EDGE_VOXELS

logger = logging.getLogger(__name__)

FACE_EPS: float = 1e-6  # voxel units; ties on a voxel face go to the upper voxel
_RAY_JITTER = np.array([3.1e-7, 1.7e-7])  # voxel units; keeps parity rays off shared mesh edges
SMALL_BOX_VOXELS = 27  # triangles whose bounding box spans at most this many voxels skip the lattice


def _check_axis_aligned(grid: VoxelGridSpec) -> None:
    if not np.allclose(grid.rotation, np.eye(3)):
        raise ValueError("voxelization needs a world-aligned grid (rotation = identity)")


def points_to_flat_index(grid: VoxelGridSpec, points: np.ndarray) -> np.ndarray:
    """``[N, 3]`` world points -> unique flat indices (C order) of the voxels holding them, inside only."""
    g = (np.asarray(points, dtype=np.float64) - grid.origin) / grid.voxel_size
    idx = np.floor(g + FACE_EPS).astype(np.int64)
    shape = np.asarray(grid.shape)
    inside = np.all((idx >= 0) & (idx < shape), axis=1)
    idx = idx[inside]
    return np.unique(np.ravel_multi_index(idx.T, grid.shape))


def _lattice(n: int) -> np.ndarray:
    """``[P, 2]`` barycentric weights (b1, b2) of the lattice ``i/n, j/n`` with ``i + j <= n``."""
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = (i + j) <= n
    return np.stack([i[keep], j[keep]], axis=1).astype(np.float64) / n


def _lattice_blocks(n: int, max_points: int) -> Iterator[np.ndarray]:
    """:func:`_lattice` ``(n)`` in blocks of at most ``max_points`` points (all of it in one when it fits).

    A large triangle's lattice has ``(n + 1)(n + 2) / 2`` points; blocks keep the memory of one
    chunk of :func:`surface_voxels` bounded whatever the triangle's size.
    """
    if (n + 1) * (n + 2) // 2 <= max_points:
        yield _lattice(n)
        return
    rows: list[np.ndarray] = []
    count = 0
    for i in range(n + 1):
        for start in range(0, n - i + 1, max_points):
            j = np.arange(start, min(n - i + 1, start + max_points))
            if count + len(j) > max_points and rows:
                yield np.concatenate(rows).astype(np.float64) / n
                rows, count = [], 0
            rows.append(np.stack([np.full(len(j), i), j], axis=1))
            count += len(j)
    if rows:
        yield np.concatenate(rows).astype(np.float64) / n


_NEIGHBOURS = np.stack(np.meshgrid(*([np.arange(-1, 2)] * 3), indexing="ij"), axis=-1).reshape(-1, 3)


def _min3(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    return np.minimum(np.minimum(a, b), c)


def _max3(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    return np.maximum(np.maximum(a, b), c)


def _sum3(x: np.ndarray) -> np.ndarray:  # x: [N, 3]
    """``x.sum(axis=1)`` with the same rounding (numpy adds 3 values left to right), without its slow reduction."""
    return (x[:, 0] + x[:, 1]) + x[:, 2]


def triangle_box_overlap(
    tri: np.ndarray,  # [N, 3, 3] triangle corners, grid units, relative to the box centre
    half: float,
) -> np.ndarray:
    """``[N]`` bool: does each triangle overlap the axis-aligned cube of half-size ``half`` at the origin.

    The separating-axis test of Akenine-Moeller (2001): the 3 box normals, the triangle normal and
    the 9 cross products of box axes and triangle edges. Written with elementwise ops on the three
    corners (numpy reductions over an axis of length 3 are slow).
    """
    v0, v1, v2 = tri[:, 0], tri[:, 1], tri[:, 2]
    lo = _min3(v0, v1, v2)
    hi = _max3(v0, v1, v2)
    inside = (lo <= half) & (hi >= -half)
    ok = inside[:, 0] & inside[:, 1] & inside[:, 2]
    e = (v1 - v0, v2 - v1, v0 - v2)
    n = np.cross(e[0], e[1])
    ok &= np.abs(_sum3(n * v0)) <= half * _sum3(np.abs(n))
    # Edge axes a_k x e_j; with (x, y, z) the components of e_j: a_x x e = (0, -z, y), a_y x e = (z, 0, -x),
    # a_z x e = (-y, x, 0). Projections of the corners onto each axis use two components only.
    for ej in e:
        ex, ey, ez = ej[:, 0], ej[:, 1], ej[:, 2]
        for (i, j), (ci, cj) in (((1, 2), (-ez, ey)), ((0, 2), (ez, -ex)), ((0, 1), (-ey, ex))):
            p0 = ci * v0[:, i] + cj * v0[:, j]
            p1 = ci * v1[:, i] + cj * v1[:, j]
            p2 = ci * v2[:, i] + cj * v2[:, j]
            r = half * (np.abs(ci) + np.abs(cj))
            ok &= (_min3(p0, p1, p2) <= r) & (_max3(p0, p1, p2) >= -r)
    return ok


def surface_voxels(
    vertices: np.ndarray,  # [V, 3] world
    faces: np.ndarray,  # [T, 3] vertex indices
    grid: VoxelGridSpec,
    max_candidates_per_chunk: int = 1_000_000,
) -> np.ndarray:
    """Flat indices of the voxels the triangles overlap (exact triangle-box test; see the module docstring)."""
    _check_axis_aligned(grid)
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]  # [T, 3, 3]
    if len(tri) == 0:
        return np.zeros(0, dtype=np.int64)
    # Grid units, nudged by FACE_EPS so a triangle on a voxel face belongs to the upper voxel only.
    g = (tri - grid.origin) / grid.voxel_size + FACE_EPS
    shape = np.asarray(grid.shape)
    # Triangles wholly outside the grid touch none of its voxels (and a far one would cost the most).
    near_grid = (_max3(g[:, 0], g[:, 1], g[:, 2]) >= -1) & (_min3(g[:, 0], g[:, 1], g[:, 2]) <= shape + 1)
    g = g[near_grid[:, 0] & near_grid[:, 1] & near_grid[:, 2]]
    if len(g) == 0:
        return np.zeros(0, dtype=np.int64)
    e = np.linalg.norm(g[:, [1, 2, 0]] - g, axis=-1)  # [T, 3] edge lengths
    edges = _max3(e[:, 0], e[:, 1], e[:, 2])
    longest = float(edges.max())
    if not np.isfinite(longest) or longest > MAX_TRIANGLE_EDGE_VOXELS:
        raise ValueError(
            f"surface_voxels: a triangle edge of {longest * grid.voxel_size:.6g} m ({longest:.0f} voxels of "
            f"{grid.voxel_size} m) exceeds the limit of {MAX_TRIANGLE_EDGE_VOXELS} voxels: a stray vertex? "
            "check units"
        )
    # Small triangles (a scan's, a few cm): the voxels of their bounding box are the candidates.
    lo = np.floor(_min3(g[:, 0], g[:, 1], g[:, 2])).astype(np.int64)
    ext = np.floor(_max3(g[:, 0], g[:, 1], g[:, 2])).astype(np.int64) - lo + 1
    small = ext[:, 0] * ext[:, 1] * ext[:, 2] <= SMALL_BOX_VOXELS
    found = [_small_triangle_voxels(g[small], lo[small], ext[small], grid, max_candidates_per_chunk)]
    g, edges = g[~small], edges[~small]
    if len(g) == 0:
        return np.unique(np.concatenate(found))
    # Lattice spacing <= 1 voxel: every point of the triangle is within one voxel of a sample, so
    # the 27-neighbourhood of the sampled voxels holds every voxel the triangle touches.
    n_sub = np.maximum(1, np.ceil(edges)).astype(np.int64)
    pad_shape = tuple(int(x) + 2 for x in shape)
    n_pad = int(np.prod(pad_shape))
    points_per_chunk = max(1, max_candidates_per_chunk // len(_NEIGHBOURS))
    blocks = ((n, b) for n in np.unique(n_sub) for b in _lattice_blocks(int(n), points_per_chunk))
    for n, bary in blocks:  # bary: [P, 2], one block of the lattice of the triangles with n_sub == n
        t_all = g[n_sub == n]
        step = max(1, points_per_chunk // len(bary))
        for s in range(0, len(t_all), step):
            tc = t_all[s : s + step]
            a, ab, ac = tc[:, 0], tc[:, 1] - tc[:, 0], tc[:, 2] - tc[:, 0]
            pts = a[:, None] + bary[None, :, :1] * ab[:, None] + bary[None, :, 1:] * ac[:, None]  # [Tc, P, 3]
            # Unique (triangle, sampled voxel) pairs via 1-D keys on the grid padded by one voxel.
            cells = np.clip(np.floor(pts).astype(np.int64), -1, shape) + 1  # [Tc, P, 3] padded index
            tid = np.broadcast_to(np.arange(len(tc))[:, None], cells.shape[:2]).reshape(-1)
            key = np.unique(tid * n_pad + np.ravel_multi_index(cells.reshape(-1, 3).T, pad_shape))
            ptid, pcell = key // n_pad, np.stack(np.unravel_index(key % n_pad, pad_shape), axis=1) - 1
            cand = (pcell[:, None, :] + _NEIGHBOURS[None]).reshape(-1, 3)
            ctid = np.repeat(ptid, len(_NEIGHBOURS))
            inside = np.all((cand >= 0) & (cand < shape), axis=1)
            key = np.unique(ctid[inside] * grid.num_voxels + np.ravel_multi_index(cand[inside].T, grid.shape))
            ctid, flat = key // grid.num_voxels, key % grid.num_voxels
            centres = np.stack(np.unravel_index(flat, grid.shape), axis=1) + 0.5
            # Cheap plane test first: most of the 27-neighbourhood lies off the triangle's plane.
            nrm = np.cross(tc[:, 1] - tc[:, 0], tc[:, 2] - tc[:, 0])[ctid]
            near = np.abs((nrm * (centres - tc[ctid, 0])).sum(axis=1)) <= 0.5 * np.abs(nrm).sum(axis=1)
            ctid, flat, centres = ctid[near], flat[near], centres[near]
            # Shrink the cube by a hair so that touching a face (after the nudge) is not overlap.
            hit = triangle_box_overlap(tc[ctid] - centres[:, None, :], 0.5 - 0.5 * FACE_EPS)
            found.append(flat[hit])
    return np.unique(np.concatenate(found))


def _small_triangle_voxels(
    g: np.ndarray,  # [T, 3, 3] triangles, grid units (nudged by FACE_EPS)
    lo: np.ndarray,  # [T, 3] first voxel of each triangle's bounding box
    ext: np.ndarray,  # [T, 3] voxels of the bounding box along each axis
    grid: VoxelGridSpec,
    max_candidates_per_chunk: int,
) -> np.ndarray:
    """Flat indices of the voxels the triangles overlap, testing every voxel of each bounding box.

    Every voxel a triangle overlaps lies in its bounding box, so this is exact; it is the fast path
    for the many small triangles of a scan (no lattice, no de-duplication of candidates per triangle).
    """
    if len(g) == 0:
        return np.zeros(0, dtype=np.int64)
    shape = np.asarray(grid.shape)
    counts = ext[:, 0] * ext[:, 1] * ext[:, 2]
    per_chunk = max(1, max_candidates_per_chunk // SMALL_BOX_VOXELS)
    found = []
    for s in range(0, len(g), per_chunk):
        tc, lc, ec, cc = (
            g[s : s + per_chunk],
            lo[s : s + per_chunk],
            ext[s : s + per_chunk],
            counts[s : s + per_chunk],
        )
        owner = np.repeat(np.arange(len(tc)), cc)
        local = np.arange(cc.sum()) - np.repeat(np.cumsum(cc) - cc, cc)
        e = ec[owner]
        d = np.stack([local // (e[:, 1] * e[:, 2]), (local // e[:, 2]) % e[:, 1], local % e[:, 2]], axis=1)
        cand = lc[owner] + d
        ok = (cand >= 0) & (cand < shape)
        inside = ok[:, 0] & ok[:, 1] & ok[:, 2]
        owner, cand = owner[inside], cand[inside]
        centres = cand + 0.5
        nrm = np.cross(tc[:, 1] - tc[:, 0], tc[:, 2] - tc[:, 0])[owner]
        near = np.abs(_sum3(nrm * (centres - tc[owner, 0]))) <= 0.5 * _sum3(np.abs(nrm))
        owner, cand, centres = owner[near], cand[near], centres[near]
        hit = triangle_box_overlap(tc[owner] - centres[:, None, :], 0.5 - 0.5 * FACE_EPS)
        found.append(np.ravel_multi_index(cand[hit].T, grid.shape))
    return np.unique(np.concatenate(found))


def surface_voxels_reference(
    vertices: np.ndarray,  # [V, 3] world
    faces: np.ndarray,  # [T, 3]
    grid: VoxelGridSpec,
) -> np.ndarray:
    """Slow reference: the triangle-box test of every triangle against every voxel of the grid."""
    g = (np.asarray(vertices, dtype=np.float64)[np.asarray(faces)] - grid.origin) / grid.voxel_size + FACE_EPS
    centres = np.stack(np.unravel_index(np.arange(grid.num_voxels), grid.shape), axis=1) + 0.5
    hit = np.zeros(grid.num_voxels, dtype=bool)
    for t in g:
        hit |= triangle_box_overlap(t[None] - centres[:, None, :], 0.5 - 0.5 * FACE_EPS)
    return np.flatnonzero(hit)


def _inside_by_parity(tri: np.ndarray, grid: VoxelGridSpec) -> np.ndarray:
    """Flat indices of voxels whose centre is inside the closed surface ``tri`` (``[T, 3, 3]`` world)."""
    vs = grid.voxel_size
    g = (tri - grid.origin) / vs - 0.5  # continuous coordinates where voxel centres are integers
    shape = np.asarray(grid.shape)
    lo = np.clip(np.ceil(g[:, :, :2].min(axis=1)).astype(np.int64), 0, shape[:2])
    hi = np.clip(np.floor(g[:, :, :2].max(axis=1)).astype(np.int64) + 1, 0, shape[:2])
    ni, nj = np.maximum(hi[:, 0] - lo[:, 0], 0), np.maximum(hi[:, 1] - lo[:, 1], 0)
    counts = ni * nj
    keep = counts > 0
    if not keep.any():
        return np.zeros(0, dtype=np.int64)
    g, lo, ni, nj, counts = g[keep], lo[keep], ni[keep], nj[keep], counts[keep]
    t_idx = np.repeat(np.arange(len(g)), counts)
    local = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    ci = lo[t_idx, 0] + local // nj[t_idx]
    cj = lo[t_idx, 1] + local % nj[t_idx]
    px, py = ci + _RAY_JITTER[0], cj + _RAY_JITTER[1]
    a, b, c = g[t_idx, 0], g[t_idx, 1], g[t_idx, 2]
    # 2D edge functions of the projected triangle at the (jittered) column centre.
    w0 = (b[:, 0] - px) * (c[:, 1] - py) - (c[:, 0] - px) * (b[:, 1] - py)
    w1 = (c[:, 0] - px) * (a[:, 1] - py) - (a[:, 0] - px) * (c[:, 1] - py)
    w2 = (a[:, 0] - px) * (b[:, 1] - py) - (b[:, 0] - px) * (a[:, 1] - py)
    area = w0 + w1 + w2
    hit = (np.abs(area) > 1e-12) & (((w0 >= 0) & (w1 >= 0) & (w2 >= 0)) | ((w0 <= 0) & (w1 <= 0) & (w2 <= 0)))
    if not hit.any():
        return np.zeros(0, dtype=np.int64)
    w0, w1, w2, area = w0[hit], w1[hit], w2[hit], area[hit]
    z = (w0 * a[hit, 2] + w1 * b[hit, 2] + w2 * c[hit, 2]) / area  # crossing height, voxel-centre units
    k0 = np.clip(np.ceil(z).astype(np.int64), 0, shape[2])  # first centre above the crossing
    toggles = np.zeros((shape[0], shape[1], shape[2] + 1), dtype=np.int32)
    np.add.at(toggles, (ci[hit], cj[hit], k0), 1)
    inside = (np.cumsum(toggles, axis=2)[:, :, : shape[2]] % 2) == 1
    return np.flatnonzero(inside)


def filled_voxels(mesh: trimesh.Trimesh, grid: VoxelGridSpec, name: str = "") -> np.ndarray:
    """Flat indices of a solid's voxels: centres inside the mesh plus the surface voxels.

    A mesh that is not watertight has no inside; its convex hull is filled instead (with a
    warning), which is right for the box- and prism-like furniture of the scenes.
    """
    _check_axis_aligned(grid)
    closed = mesh
    if not mesh.is_watertight:
        logger.warning("solid part %r is not watertight; filling its convex hull", name)
        closed = mesh.convex_hull
    # Work on the crop around the mesh: the parity volume is then small.
    lo_idx = np.floor((closed.bounds[0] - grid.origin) / grid.voxel_size).astype(np.int64) - 1
    hi_idx = np.ceil((closed.bounds[1] - grid.origin) / grid.voxel_size).astype(np.int64) + 1
    sub = grid.crop(lo_idx, hi_idx)
    offset = np.clip(lo_idx, 0, np.asarray(grid.shape))
    tri = np.asarray(closed.vertices, dtype=np.float64)[np.asarray(closed.faces)]
    inner_sub = _inside_by_parity(tri, sub)
    inner = np.ravel_multi_index(
        tuple(np.stack(np.unravel_index(inner_sub, sub.shape)) + offset[:, None]), grid.shape
    )
    surface = surface_voxels(closed.vertices, closed.faces, grid)
    return np.union1d(inner, surface)


def filled_voxels_reference(mesh: trimesh.Trimesh, grid: VoxelGridSpec) -> np.ndarray:
    """Slow reference for the inside part of :func:`filled_voxels`: ``trimesh`` containment of every centre."""
    centres = grid.centers().reshape(-1, 3)
    return np.flatnonzero(mesh.contains(centres))
