"""Each scripted agent raises coverage on the bundled two-room scene; the frontier explorer beats the random walk."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.scripted import (
    ForwardTurnAgent,
    FrontierAgent,
    RandomWalkAgent,
    WaypointReplayAgent,
    make_agent,
)
from tests.agents.conftest import run_agent


@pytest.mark.parametrize("name", ["random", "forward_turn", "frontier"])
def test_scripted_agent_raises_coverage(explore_env, test_scene, name):
    first, last = run_agent(explore_env, test_scene, make_agent(name, seed=1), steps=60, seed=1)
    assert last["explored_area_m2"] > first["explored_area_m2"] + 1.0


def test_frontier_beats_random_walk(explore_env, test_scene):
    steps = 150
    areas = {}
    for agent in (FrontierAgent(seed=0), RandomWalkAgent(seed=0)):
        _, last = run_agent(explore_env, test_scene, agent, steps=steps, seed=0)
        areas[agent.name] = last["explored_area_m2"]
    assert areas["frontier"] > 1.2 * areas["random"], areas


def test_forward_turn_turns_only_after_a_collision():
    agent = ForwardTurnAgent(seed=0)
    agent.reset(seed=0)
    assert agent.act({}, {"collided": False}) == 0
    turn = agent.act({}, {"collided": True})
    assert turn in (1, 2)


def test_waypoint_replay_walks_the_waypoints(explore_env, test_scene):
    # Waypoints from the env's navigation grid: a start pose and a free point a metre or two away.
    explore_env.reset(seed=5, options={"scene": test_scene})
    nav = explore_env.unwrapped.navigation
    rng = np.random.default_rng(0)
    start = nav.sample_free_xy(rng, 0.3)
    goal = None
    for _ in range(200):
        cand = nav.sample_free_xy(rng, 0.3)
        d = cand - start
        # a straight free segment, so that the walk does not need planning
        if 1.0 < np.hypot(*d) < 2.0 and all(nav.is_free(start + t * d) for t in np.linspace(0, 1, 20)):
            goal = cand
            break
    assert goal is not None, "no straight free segment found in the test scene"
    yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
    waypoints = np.array([[start[0], start[1], 0.0], [goal[0], goal[1], yaw + math.pi / 2]])
    agent = WaypointReplayAgent(waypoints)
    first, last = run_agent(explore_env, test_scene, agent, steps=40, seed=5)
    assert agent.finished
    pose = explore_env.unwrapped.agent_pose
    assert np.hypot(pose.x - goal[0], pose.y - goal[1]) <= agent.config.reach_m + 1e-6
    assert abs(math.remainder(pose.yaw - (yaw + math.pi / 2), 2 * math.pi)) <= math.radians(15) + 1e-6
    assert last["explored_area_m2"] > first["explored_area_m2"]


def test_frontier_needs_map_and_pose():
    with pytest.raises(KeyError, match="map"):
        FrontierAgent().act({"pose": np.zeros(4, np.float32)}, {})


def test_frontier_episodes_after_a_reset_start_from_a_blank_memory(explore_env, test_scene):
    agent = FrontierAgent(seed=0)
    _, a = run_agent(explore_env, test_scene, agent, steps=15, seed=2)
    assert agent.memory is not None and agent.memory.state.any()
    _, b = run_agent(explore_env, test_scene, agent, steps=15, seed=2)  # same start, same walk
    assert b["explored_area_m2"] == pytest.approx(a["explored_area_m2"])
