"""Collision raster, configuration space, sliding and start sampling of the cylinder agent."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpocc_env.agent import AgentConfig, build_navigation_grid, navigation_grid
from gpocc_env.agent.band_raster import clip_to_band
from gpocc_env.agent.collision import _clip_polygon_z, obstacle_raster, obstacle_raster_reference
from gpocc_env.scenes import ScenePart, SemanticScene
from tests.gpocc_env.agent.fake_scenes import box_room

AGENT = AgentConfig()


@pytest.fixture(scope="module")
def room():
    return box_room(size=(4.0, 3.0), divider=True)


@pytest.fixture(scope="module")
def nav(room):
    return build_navigation_grid(room, AGENT)


def _reference_obstacles(origin, shape, cell, boxes):
    """Slow reference: cells whose centre is within half a cell diagonal of an axis-aligned footprint."""
    tol = 0.5 * math.sqrt(2.0) * cell
    out = np.zeros(shape, dtype=bool)
    for i in range(shape[0]):
        for j in range(shape[1]):
            x, y = origin + (np.array([i, j]) + 0.5) * cell
            for (x0, y0), (x1, y1) in boxes:
                if x0 - tol <= x <= x1 + tol and y0 - tol <= y <= y1 + tol:
                    out[i, j] = True
    return out


def test_obstacle_raster_matches_reference_footprints():
    scene = box_room(size=(2.0, 1.5), divider=True, table=True)
    agent = AgentConfig(collision_cell=0.05)
    obstacles, floor, origin = obstacle_raster(scene, agent)
    # Geometry in the band [0.1, 1.5]: four walls, the divider, the table (0.75 m high); floor / ceiling are outside it.
    boxes = [
        ((-0.1, -0.1), (0.0, 1.6)),
        ((2.0, -0.1), (2.1, 1.6)),
        ((0.0, -0.1), (2.0, 0.0)),
        ((0.0, 1.5), (2.0, 1.6)),
        ((0.95, 0.0), (1.05, 0.9)),
        ((0.8, 0.5), (1.6, 1.1)),
    ]
    ref = _reference_obstacles(origin, obstacles.shape, 0.05, boxes) | ~floor
    # The clipped-triangle raster marks within half a diagonal of each triangle; for boxes that equals the footprint test.
    assert np.array_equal(obstacles, ref)


def _random_scene(seed: int) -> SemanticScene:
    """A room plus a soup of random triangles crossing the height band in every way (tilted, vertical, clipped)."""
    import trimesh

    rng = np.random.default_rng(seed)
    room = box_room(size=(3.0, 2.5), divider=True)
    centres = rng.uniform([0.2, 0.2, -0.3], [2.8, 2.3, 1.9], size=(300, 1, 3))
    tris = centres + rng.normal(scale=0.25, size=(300, 3, 3))
    tris[:40, :, 2] = tris[:40, :1, 2]  # horizontal ones
    tris[40:60, 1] = tris[40:60, 0] + [0, 0, 0.5]  # vertical slivers
    soup = trimesh.Trimesh(tris.reshape(-1, 3), np.arange(900).reshape(-1, 3), process=False)
    return SemanticScene([*room.parts, ScenePart(soup, 11, 99, "shell", "soup")], room.floor_polygons)


@pytest.mark.parametrize("seed", [0, 1])
def test_vectorised_obstacle_raster_equals_the_per_triangle_reference(seed):
    scene = _random_scene(seed)
    agent = AgentConfig(collision_cell=0.04)
    fast, floor, origin = obstacle_raster(scene, agent)
    slow, floor_ref, origin_ref = obstacle_raster_reference(scene, agent)
    assert np.array_equal(origin, origin_ref) and np.array_equal(floor, floor_ref)
    assert fast.sum() > (~floor).sum() + 100  # the soup marks cells
    assert np.array_equal(fast, slow)


def test_vectorised_band_clip_equals_the_scalar_clip():
    rng = np.random.default_rng(3)
    tris = rng.uniform(-1, 2.5, size=(500, 3, 3))
    poly, count = clip_to_band(tris, 0.1, 1.5)
    for t, p, n in zip(tris, poly, count, strict=True):
        ref = _clip_polygon_z(_clip_polygon_z(t, 0.1, keep_above=True), 1.5, keep_above=False)
        assert n == len(ref)
        np.testing.assert_array_equal(p[:n], ref)


def test_clearance_matches_brute_force(nav):
    rng = np.random.default_rng(0)
    obst = np.argwhere(nav.obstacles)
    for flat in rng.choice(np.flatnonzero(~nav.obstacles), size=20, replace=False):
        ij = np.array(np.unravel_index(flat, nav.obstacles.shape))
        d = np.min(np.linalg.norm(obst - ij, axis=1)) * nav.cell - 0.5 * nav.cell
        assert nav.clearance[tuple(ij)] == pytest.approx(max(d, 0.0), abs=1e-5)


def test_free_space_respects_radius_and_walls(nav):
    assert nav.is_free(np.array([1.0, 1.0]))
    assert not nav.is_free(np.array([0.1, 1.0]))  # closer than the radius to the west wall
    assert nav.is_free(np.array([0.25, 1.0]))
    assert not nav.is_free(np.array([2.0, 0.5]))  # inside the divider
    assert not nav.is_free(np.array([-0.5, 1.0]))  # outside the floor
    assert not nav.is_free(np.array([3.2, 2.3]))  # the table


def test_random_walks_never_cross_walls(nav):
    rng = np.random.default_rng(1)
    pos = np.array([1.0, 1.0])
    for _ in range(3000):
        yaw = rng.uniform(-math.pi, math.pi)
        delta = rng.uniform(0.05, 0.5) * np.array([math.cos(yaw), math.sin(yaw)])
        new, _ = nav.move(pos, delta, sliding=bool(rng.integers(2)))
        assert nav.is_free(new)
        assert 0.18 - 1e-9 <= new[0] <= 4.0 - 0.18 + 1e-9 and 0.18 - 1e-9 <= new[1] <= 3.0 - 0.18 + 1e-9
        # The divider (x = 2 +- 0.05, y < 1.8) is never crossed: a crossing segment would pass below y = 1.8.
        if (pos[0] - 2.0) * (new[0] - 2.0) < 0:
            t = (2.0 - pos[0]) / (new[0] - pos[0])
            assert pos[1] + t * (new[1] - pos[1]) > 1.8 + 0.18 - nav.cell
        pos = new


def test_sliding_along_a_wall(nav):
    start = np.array([1.0, 0.4])
    delta = np.array([0.0, -0.5]) + np.array([0.3, 0.0])  # into the south wall, with a sideways part
    slid, collided = nav.move(start, delta, sliding=True)
    stopped, collided2 = nav.move(start, delta, sliding=False)
    assert collided and collided2
    assert slid[0] > stopped[0] + 0.1  # kept moving along the wall
    assert slid[1] == pytest.approx(stopped[1], abs=2 * nav.cell)  # pressed against the same wall
    free_end, hit = nav.move(start, np.array([0.3, 0.0]))
    assert not hit and np.allclose(free_end, start + np.array([0.3, 0.0]))


def test_start_sampling_is_seeded_and_free(nav):
    a = [nav.sample_free_xy(np.random.default_rng(5), 0.1) for _ in range(3)]
    b = [nav.sample_free_xy(np.random.default_rng(5), 0.1) for _ in range(3)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    rng = np.random.default_rng(0)
    for _ in range(50):
        xy = nav.sample_free_xy(rng, 0.1)
        assert nav.is_free(xy) and nav.clearance_at(xy) >= 0.18 + 0.1 - 1e-6


def test_navigation_grid_is_cached_per_scene(room):
    assert navigation_grid(room, AGENT) is navigation_grid(room, AGENT)
    assert navigation_grid(room, AgentConfig(radius=0.25)) is not navigation_grid(room, AGENT)


def test_navigation_grid_disk_cache_reads_back_the_same_grid(tmp_path, monkeypatch):
    import gpocc_env.agent.collision as collision

    agent = AgentConfig(collision_cell=0.05)
    built = build_navigation_grid(box_room(divider=True), agent, disk_cache=True, cache_dir=tmp_path)
    assert len(list((tmp_path / "navigation").glob("*.npz"))) == 1

    def no_raster(*args, **kwargs):
        raise AssertionError("the cached grid should have been read")

    monkeypatch.setattr(collision, "obstacle_raster", no_raster)
    again = build_navigation_grid(box_room(divider=True), agent, disk_cache=True, cache_dir=tmp_path)
    for name in ("origin", "obstacles", "clearance", "free", "reachable"):
        assert np.array_equal(getattr(built, name), getattr(again, name))
    with pytest.raises(AssertionError, match="should have been read"):  # another agent is another entry
        build_navigation_grid(
            box_room(divider=True), AgentConfig(collision_cell=0.04), disk_cache=True, cache_dir=tmp_path
        )
