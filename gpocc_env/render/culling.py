"""Frustum culling for the direct pass: triangle soups cut into spatial chunks, drawn only when in view.

On llvmpipe a frame's cost is mostly vertex work (~0.1 us per vertex on this project's CPU, the
~10k vertices of a furnished apartment cost more than filling the 128 x 128 pixels), and a camera
with a 90 deg field of view sees a fraction of a multi-room scene. So each batch's triangles are
sorted into square ``tile_m`` cells of the floor plan by their centroid, each cell a contiguous
vertex range with its bounding box, and each frame draws (with one ``glMultiDrawArrays`` per batch)
the ranges whose box is not entirely outside one of the six frustum planes. The test is
conservative (a box outside no single plane is drawn), so the image is exactly the unculled one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class ChunkedSoup:
    """A triangle soup reordered into spatial chunks.

    Attributes:
        order: ``[3T]`` int64 corner indices: new corner ``n`` is old corner ``order[n]`` (triangles kept whole).
        first: ``[C]`` int32 first corner of each chunk in the reordered soup.
        count: ``[C]`` int32 corners of each chunk (a multiple of 3).
        lo: ``[C, 3]`` float64 world minimum corner of each chunk's box.
        hi: ``[C, 3]`` float64 world maximum corner of each chunk's box.
    """

    order: np.ndarray
    first: np.ndarray
    count: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


def chunk_triangle_soup(positions: np.ndarray, tile_m: float) -> ChunkedSoup:  # positions: [3T, 3] world
    """Sort the triangles of a soup into ``tile_m`` x ``tile_m`` floor-plan cells (by centroid)."""
    if not tile_m > 0:
        raise ValueError(f"chunk_triangle_soup: tile_m must be positive, got {tile_m}")
    tri = np.asarray(positions, dtype=np.float64).reshape(-1, 3, 3)  # [T, 3 corners, 3]
    if len(tri) == 0:
        empty = np.zeros(0, dtype=np.int32)
        return ChunkedSoup(np.zeros(0, np.int64), empty, empty, np.zeros((0, 3)), np.zeros((0, 3)))
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]  # elementwise: numpy reductions over an axis of 3 are slow
    cell = np.floor(((a[:, :2] + b[:, :2] + c[:, :2]) / 3.0) / tile_m).astype(np.int64)  # [T, 2]
    # One int per cell, in the lexicographic order of (x cell, y cell): the same chunk order as
    # ``np.unique(cell, axis=0)``, without its slow row-wise sort on large scans.
    cell -= cell.min(axis=0)
    flat = cell[:, 0] * (int(cell[:, 1].max()) + 1) + cell[:, 1]
    tri_order = np.argsort(flat, kind="stable")  # one sort: chunks in key order, triangles in file order
    sorted_key = flat[tri_order]
    starts = np.concatenate([[0], np.flatnonzero(np.diff(sorted_key)) + 1])
    counts = np.diff(np.append(starts, len(tri)))  # triangles per chunk
    tri_lo = np.minimum(np.minimum(a, b), c)[tri_order]
    tri_hi = np.maximum(np.maximum(a, b), c)[tri_order]
    lo = np.minimum.reduceat(tri_lo, starts, axis=0)
    hi = np.maximum.reduceat(tri_hi, starts, axis=0)
    order = (tri_order[:, None] * 3 + np.arange(3)).reshape(-1)
    return ChunkedSoup(order, (3 * starts).astype(np.int32), (3 * counts).astype(np.int32), lo, hi)


def frustum_planes(view_proj: np.ndarray) -> np.ndarray:  # view_proj: [4, 4] world -> clip
    """``[6, 4]`` planes ``(a, b, c, d)``: a point ``p`` is inside when ``a p_x + b p_y + c p_z + d >= 0`` for all.

    Gribb & Hartmann's extraction from the clip-space conditions ``-w <= x, y, z <= w``.
    """
    m = np.asarray(view_proj, dtype=np.float64)
    return np.stack([m[3] + m[0], m[3] - m[0], m[3] + m[1], m[3] - m[1], m[3] + m[2], m[3] - m[2]])


def boxes_in_frustum(
    planes: np.ndarray,  # [6, 4] from frustum_planes
    lo: np.ndarray,  # [C, 3] world box minima
    hi: np.ndarray,  # [C, 3] world box maxima
) -> np.ndarray:
    """``[C]`` bool: False only for boxes entirely on the outer side of some plane (conservative)."""
    normal, offset = planes[:, :3], planes[:, 3]
    # The box corner farthest along each plane's normal: if even it is outside, the box is.
    far = np.where(normal[None] >= 0, hi[:, None, :], lo[:, None, :])  # [C, 6, 3]
    return np.all(np.einsum("cpk,pk->cp", far, normal) + offset[None] >= 0, axis=1)


def reference_boxes_in_frustum(planes: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Loop version of :func:`boxes_in_frustum` over the 8 corners of every box (for tests)."""
    out = np.zeros(len(lo), dtype=bool)
    for c in range(len(lo)):
        corners = np.array(
            [
                [x, y, z]
                for x in (lo[c, 0], hi[c, 0])
                for y in (lo[c, 1], hi[c, 1])
                for z in (lo[c, 2], hi[c, 2])
            ]
        )
        out[c] = all(np.any(corners @ p[:3] + p[3] >= 0) for p in planes)
    return out


def visible_ranges(soup: ChunkedSoup, visible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(first, count)`` int32 of the visible chunks, adjacent ones merged into one range."""
    first, count = soup.first[visible], soup.count[visible]
    if len(first) <= 1:
        return first, count
    # A chunk that starts where the previous visible one ended continues its range.
    new = np.ones(len(first), dtype=bool)
    new[1:] = first[1:] != first[:-1] + count[:-1]
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], len(first))
    merged_first = first[starts]
    merged_count = (first[ends - 1] + count[ends - 1] - merged_first).astype(np.int32)
    return merged_first, merged_count
