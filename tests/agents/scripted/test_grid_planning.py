from __future__ import annotations

import numpy as np
import pytest

from agents.scripted import grid_planning as gp


def _random_grid(seed: int, shape=(40, 50), p_free=0.7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.random(shape) < p_free


@pytest.mark.parametrize("seed", range(5))
def test_bfs_matches_queue_reference(seed):
    grid = _random_grid(seed)
    start = (20, 25)
    grid[start] = True
    np.testing.assert_array_equal(gp.bfs_distances(grid, start), gp.bfs_distances_reference(grid, start))


def test_bfs_stop_keeps_exact_distances_up_to_the_stop_ring():
    grid = _random_grid(7)
    start = (5, 5)
    grid[start] = True
    full = gp.bfs_distances_reference(grid, start)
    stop = np.zeros_like(grid)
    far = np.argwhere(full == 12)[0]
    stop[tuple(far)] = True
    early = gp.bfs_distances(grid, start, stop)
    assert early[tuple(far)] == 12
    within = (full >= 0) & (full <= 12)
    np.testing.assert_array_equal(early[within], full[within])
    assert np.all(early[full > 12] == gp.UNREACHED)


def test_path_is_connected_traversable_and_shortest():
    grid = _random_grid(3)
    start = (20, 25)
    grid[start] = True
    dist = gp.bfs_distances(grid, start)
    goal = tuple(int(v) for v in np.argwhere(dist == dist.max())[0])
    path = gp.path_to(dist, goal)
    assert path[0] == start and path[-1] == goal
    assert len(path) == dist[goal] + 1
    steps = np.abs(np.diff(np.array(path), axis=0))
    assert steps.max() <= 1 and np.all(steps.sum(axis=1) >= 1)
    assert all(grid[c] for c in path[1:])


def test_path_to_unreached_goal_raises():
    grid = np.zeros((5, 5), dtype=bool)
    dist = gp.bfs_distances(grid, (0, 0))
    with pytest.raises(ValueError, match="not reachable"):
        gp.path_to(dist, (4, 4))


def test_frontier_cells_are_free_cells_touching_unknown():
    free = np.zeros((6, 6), dtype=bool)
    unknown = np.zeros((6, 6), dtype=bool)
    free[:, :3] = True
    unknown[:, 4:] = True  # column 3 is occupied: nothing free touches unknown
    assert not gp.frontier_cells(free, unknown).any()
    unknown[:, 3] = True
    fr = gp.frontier_cells(free, unknown)
    assert fr[:, 2].all() and not fr[:, :2].any()


def test_inflate_covers_the_disc_radius():
    obstacles = np.zeros((11, 11), dtype=bool)
    obstacles[5, 5] = True
    inflated = gp.inflate(obstacles, 2)
    assert inflated[5, 7] and inflated[3, 5] and not inflated[5, 8] and not inflated[7, 7]


def test_nearest_frontier_skips_small_clusters_and_prefers_far_enough_goals():
    dist = np.arange(10, dtype=np.int32)[None, :].repeat(3, axis=0)  # moves grow along j
    goals = np.zeros((3, 10), dtype=bool)
    goals[0, 1] = True  # a single cell, close
    goals[:, 6] = True  # a cluster of 3
    assert gp.nearest_frontier(dist, goals, min_cluster=1, min_distance=0) == (0, 1)
    assert gp.nearest_frontier(dist, goals, min_cluster=3)[1] == 6
    assert gp.nearest_frontier(dist, goals, min_cluster=1, min_distance=3)[1] == 6
    assert gp.keep_clusters(goals, 3).sum() == 3
