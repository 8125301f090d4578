"""Chunking and the frustum test of the direct pass against loop references."""

from __future__ import annotations

import numpy as np
import pytest

from gpocc_env.core.camera import CameraIntrinsics, opencv_to_opengl_pose, pose_from_yaw_pitch
from gpocc_env.render.culling import (
    boxes_in_frustum,
    chunk_triangle_soup,
    frustum_planes,
    reference_boxes_in_frustum,
    visible_ranges,
)
from gpocc_env.render.direct import projection_matrix


def _view_proj(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pose = pose_from_yaw_pitch(rng.uniform(-3, 3, 3), rng.uniform(-np.pi, np.pi), rng.uniform(-0.6, 0.6))
    proj = projection_matrix(CameraIntrinsics.from_hfov(90.0, 128, 96), 0.05, 6.0)
    return proj @ np.linalg.inv(opencv_to_opengl_pose(pose))


@pytest.mark.parametrize("seed", range(5))
def test_box_test_matches_the_corner_loop_and_keeps_every_visible_point(seed):
    rng = np.random.default_rng(100 + seed)
    lo = rng.uniform(-8, 8, (300, 3))
    hi = lo + rng.uniform(0.05, 2.0, (300, 3))
    vp = _view_proj(seed)
    planes = frustum_planes(vp)
    fast = boxes_in_frustum(planes, lo, hi)
    np.testing.assert_array_equal(fast, reference_boxes_in_frustum(planes, lo, hi))
    # Conservative: a box holding a point inside the clip volume is never culled.
    pts = rng.uniform(lo, hi)  # one point per box
    clip = np.c_[pts, np.ones(len(pts))] @ vp.T
    inside = np.all(np.abs(clip[:, :3]) <= clip[:, 3:4], axis=1) & (clip[:, 3] > 0)
    assert inside.any() and not (inside & ~fast).any()
    assert (~fast).any()  # and some boxes are culled


def test_chunking_keeps_triangles_whole_and_boxes_tight():
    rng = np.random.default_rng(0)
    tris = rng.uniform(0, 10, (200, 1, 3)) + rng.uniform(-0.2, 0.2, (200, 3, 3))
    soup = chunk_triangle_soup(tris.reshape(-1, 3), tile_m=2.0)
    assert sorted(soup.order.tolist()) == list(range(600))
    np.testing.assert_array_equal(soup.order.reshape(-1, 3) % 3, np.tile([0, 1, 2], (200, 1)))
    assert soup.count.sum() == 600 and (soup.count % 3 == 0).all()
    reordered = tris.reshape(-1, 3)[soup.order]
    for f, c, lo, hi in zip(soup.first, soup.count, soup.lo, soup.hi, strict=True):
        part = reordered[f : f + c]
        np.testing.assert_allclose(part.min(axis=0), lo)
        np.testing.assert_allclose(part.max(axis=0), hi)
        cells = np.floor(part.reshape(-1, 3, 3).mean(axis=1)[:, :2] / 2.0)
        assert len(np.unique(cells, axis=0)) == 1  # one floor-plan cell per chunk


def test_visible_ranges_merge_adjacent_chunks():
    soup = chunk_triangle_soup(np.repeat(np.arange(5.0)[:, None] * [3.0, 0, 0], 3, axis=0), tile_m=2.0)
    first, count = visible_ranges(soup, np.array([True, True, False, True, True]))
    np.testing.assert_array_equal(first, [0, 9])
    np.testing.assert_array_equal(count, [6, 6])
    assert len(visible_ranges(soup, np.zeros(5, bool))[0]) == 0
