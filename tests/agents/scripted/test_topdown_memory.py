from __future__ import annotations

import math

import numpy as np

from agents.scripted.topdown_memory import FREE, OCCUPIED, UNKNOWN, TopDownMemory

S, CELL = 16, 0.1


def _ego_cell(ahead: float, left: float) -> tuple[int, int]:
    """The env's egocentric map layout (EgocentricMapSampler): row 0 far ahead, column 0 far left."""
    return math.floor(S / 2 - ahead / CELL), math.floor(S / 2 - left / CELL)


def test_an_egocentric_cell_lands_at_its_start_frame_position():
    mem = TopDownMemory(S, CELL, size=64, agent_radius_m=0.0)
    occ = np.zeros((S, S), dtype=bool)
    occ[_ego_cell(0.55, 0.25)] = True  # 0.55 m ahead, 0.25 m to the left
    pose = np.array([1.0, -0.5, math.pi / 2])  # facing start-frame +y
    mem.update(occ, np.zeros_like(occ), pose)
    # ahead = +y, left = -x in the start frame
    expect = mem.cell_of(np.array([1.0 - 0.25, -0.5 + 0.55]))
    assert mem.state[tuple(expect)] == OCCUPIED
    assert np.count_nonzero(mem.state == OCCUPIED) == 1


def test_free_never_overwrites_occupied_and_unknown_keeps_the_grid():
    mem = TopDownMemory(S, CELL, size=64, agent_radius_m=0.0)
    occ = np.zeros((S, S), dtype=bool)
    free = np.zeros((S, S), dtype=bool)
    occ[2, 3] = True
    free[5, 5] = True
    pose = np.zeros(3)
    mem.update(occ, free, pose)
    before = mem.state.copy()
    mem.update(np.zeros_like(occ), np.ones_like(free), pose)  # everything reads free now
    assert np.all(mem.state[before == OCCUPIED] == OCCUPIED)
    assert np.all(mem.state[(before == UNKNOWN) & (mem.state != UNKNOWN)] == FREE)
    after = mem.state.copy()
    mem.update(np.zeros_like(occ), np.zeros_like(free), pose)  # all unknown: nothing changes
    np.testing.assert_array_equal(mem.state, after)


def test_footprint_is_free_and_blocked_cells_are_marked():
    mem = TopDownMemory(S, CELL, size=64, agent_radius_m=0.18)
    z = np.zeros((S, S), dtype=bool)
    mem.update(z, z, np.array([0.3, 0.3, 0.0]))
    assert mem.state[tuple(mem.cell_of(np.array([0.3, 0.3])))] == FREE
    mem.mark_blocked(np.array([0.8, 0.3]), 0.1)
    assert mem.blocked[tuple(mem.cell_of(np.array([0.8, 0.3])))]
    assert not mem.blocked[tuple(mem.cell_of(np.array([0.3, 0.3])))]
