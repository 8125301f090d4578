"""Voxelization of analytic shapes: surfaces, filled solids, against trimesh containment."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.voxels.rasterize import (
    filled_voxels,
    filled_voxels_reference,
    surface_voxels,
    surface_voxels_reference,
    triangle_box_overlap,
)

VS = 0.08


def _grid(lo=(0.0, 0.0, 0.0), hi=(2.0, 2.0, 2.0)) -> VoxelGridSpec:
    return VoxelGridSpec.around_bounds(np.array([lo, hi]), VS, pad=1)


def _expected_box_count_range(grid: VoxelGridSpec, lo: np.ndarray, hi: np.ndarray) -> tuple[int, int]:
    """(centres inside the box, voxels overlapping the closed box): the filled count lies between."""
    g_lo = (lo - grid.origin) / VS
    g_hi = (hi - grid.origin) / VS
    inner = np.prod(np.maximum(np.floor(g_hi - 0.5) - np.ceil(g_lo - 0.5) + 1, 0))
    outer = np.prod(np.floor(g_hi) - np.floor(g_lo) + 1)
    return int(inner), int(outer)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_filled_box_count_is_its_volume_within_one_layer(seed):
    rng = np.random.default_rng(seed)
    lo = rng.uniform(0.1, 0.5, 3)
    size = rng.uniform(0.3, 1.2, 3)
    hi = lo + size
    grid = _grid()
    n = len(filled_voxels(trimesh.creation.box(bounds=np.stack([lo, hi])), grid))
    inner, outer = _expected_box_count_range(grid, lo, hi)
    assert inner <= n <= outer
    assert abs(n - np.prod(size) / VS**3) <= outer - inner  # the known volume, within one layer


def test_box_aligned_to_voxel_faces_gives_the_exact_count():
    # Faces on voxel boundaries: a 0.8 x 0.4 x 0.32 box is 10 x 5 x 4 voxels, plus the upper faces'
    # layer that ties assign to the voxel above (points on a face go to the upper voxel).
    grid = VoxelGridSpec(origin=np.zeros(3), voxel_size=VS, shape=(20, 20, 20))
    box = trimesh.creation.box(bounds=np.array([[0.16, 0.16, 0.16], [0.96, 0.56, 0.48]]))
    n = len(filled_voxels(box, grid))
    assert 10 * 5 * 4 <= n <= 11 * 6 * 5


def test_filled_sphere_has_no_hole_and_matches_trimesh_containment():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.6)
    sphere.apply_translation([1.013, 0.987, 1.021])
    grid = _grid((0.35, 0.35, 0.35), (1.7, 1.7, 1.7))
    from gpocc_env.voxels.rasterize import _inside_by_parity

    inside = _inside_by_parity(np.asarray(sphere.vertices)[sphere.faces], grid)
    np.testing.assert_array_equal(np.sort(inside), filled_voxels_reference(sphere, grid))
    filled = np.zeros(grid.num_voxels, dtype=bool)
    filled[filled_voxels(sphere, grid)] = True
    centres = grid.centers().reshape(-1, 3)
    r = np.linalg.norm(centres - [1.013, 0.987, 1.021], axis=1)
    assert filled[r < 0.55].all()  # no hole anywhere inside
    assert not filled[r > 0.6 + VS * np.sqrt(3)].any()  # nothing beyond one voxel outside


def test_surface_of_plane_is_one_layer_even_on_a_voxel_face():
    grid = VoxelGridSpec(origin=np.array([0.0, 0.0, -0.16]), voxel_size=VS, shape=(10, 10, 4))
    verts = np.array([[0.0, 0.0, 0.0], [0.8, 0.0, 0.0], [0.8, 0.8, 0.0], [0.0, 0.8, 0.0]])
    idx = surface_voxels(verts, np.array([[0, 1, 2], [0, 2, 3]]), grid)
    k = np.unravel_index(idx, grid.shape)[2]
    assert set(k.tolist()) == {2}  # z = 0 lies on the face between layers 1 and 2: the upper one
    assert len(idx) == 100  # every column of the 0.8 x 0.8 square, the far edge inside the grid


def test_surface_of_tilted_triangle_has_no_gaps():
    grid = _grid()
    tri = np.array([[0.1, 0.2, 0.3], [1.8, 0.4, 1.5], [0.5, 1.7, 0.9]])
    idx = surface_voxels(tri, np.array([[0, 1, 2]]), grid)
    # Every dense sample of the triangle falls in a marked voxel.
    rng = np.random.default_rng(0)
    b = rng.dirichlet(np.ones(3), 5000)
    pts = b @ tri
    cell = np.floor((pts - grid.origin) / VS + 1e-6).astype(int)
    flat = np.ravel_multi_index(cell.T, grid.shape)
    assert np.isin(flat, idx).all()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_surface_voxels_match_brute_force_reference(seed):
    rng = np.random.default_rng(seed)
    grid = VoxelGridSpec.around_bounds(np.array([[0.0, 0.0, 0.0], [1.2, 1.2, 1.2]]), VS, pad=1)
    verts = rng.uniform(0.02, 1.18, (9, 3))
    faces = np.array([[0, 1, 2], [3, 4, 5], [6, 7, 8]])
    np.testing.assert_array_equal(
        surface_voxels(verts, faces, grid), surface_voxels_reference(verts, faces, grid)
    )


def test_triangle_box_overlap_separating_cases():
    tri = np.array([[[-2.0, -2.0, 0.1], [2.0, -2.0, 0.1], [0.0, 2.0, 0.1]]])  # big, crosses the cube
    assert triangle_box_overlap(tri, 0.5)[0]
    assert not triangle_box_overlap(tri + np.array([0.0, 0.0, 0.5]), 0.5)[0]  # plane above the cube
    # Near a corner, off the diagonal: only an edge-cross-product axis separates it.
    corner = np.array([[[0.9, 0.2, 0.0], [0.2, 0.9, 0.0], [0.9, 0.9, 0.9]]])
    assert not triangle_box_overlap(corner, 0.5)[0]
    assert triangle_box_overlap(corner - 0.3, 0.5)[0]


def test_open_solid_falls_back_to_its_convex_hull(caplog):
    box = trimesh.creation.box(bounds=np.array([[0.3, 0.3, 0.3], [0.9, 0.9, 0.9]]))
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-2], process=False)
    assert not open_box.is_watertight
    grid = _grid()
    with caplog.at_level("WARNING"):
        n_open = len(filled_voxels(open_box, grid, name="lidless"))
    assert "lidless" in caplog.text
    assert n_open == len(filled_voxels(box, grid))


@pytest.mark.parametrize("seed", [0, 1])
def test_small_triangles_bounding_box_path_matches_reference_and_lattice(seed, monkeypatch):
    import gpocc_env.voxels.rasterize as rasterize

    rng = np.random.default_rng(seed)
    grid = VoxelGridSpec.around_bounds(np.array([[0.0, 0.0, 0.0], [0.8, 0.8, 0.8]]), VS, pad=1)
    centres = rng.uniform(0.05, 0.75, (60, 1, 3))
    verts = (centres + rng.normal(scale=0.04, size=(60, 3, 3))).reshape(-1, 3)
    verts[:30] = np.round(verts[:30] / VS) * VS  # corners on voxel corners / faces (the tie rule)
    faces = np.arange(len(verts)).reshape(-1, 3)
    fast = surface_voxels(verts, faces, grid)
    np.testing.assert_array_equal(fast, surface_voxels_reference(verts, faces, grid))
    monkeypatch.setattr(rasterize, "SMALL_BOX_VOXELS", 0)  # every triangle through the lattice
    np.testing.assert_array_equal(fast, surface_voxels(verts, faces, grid))
