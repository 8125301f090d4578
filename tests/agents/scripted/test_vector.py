from __future__ import annotations

import numpy as np

from agents.scripted import ForwardTurnAgent, VectorAgents
from agents.scripted.vector import split_info, split_observation


def test_split_info_reads_gymnasium_and_sb3_batches():
    gym_infos = {
        "collided": np.array([True, False]),
        "_collided": np.array([True, True]),
        "x": np.array([1, 2]),
        "_x": np.array([False, True]),
    }
    assert split_info(gym_infos, 0) == {"collided": True}
    assert split_info(gym_infos, 1) == {"collided": False, "x": 2}
    assert split_info([{"a": 1}, {"a": 2}], 1) == {"a": 2}


def test_vector_agents_act_per_env_and_reset_on_done():
    agents = VectorAgents(lambda i: ForwardTurnAgent(seed=i), n=2, seed=0)
    obs = {"pose": np.zeros((2, 4), np.float32)}
    infos = {"collided": np.array([True, False]), "_collided": np.array([True, True])}
    actions = agents.act(obs, infos)
    assert actions.shape == (2,) and actions[0] in (1, 2) and actions[1] == 0
    # Env 0's episode ended: its agent forgets the pending turns and goes forward again.
    actions = agents.act(obs, {"collided": np.array([False, False])}, dones=np.array([True, False]))
    assert actions[0] == 0
    assert split_observation(obs, 1)["pose"].shape == (4,)


def test_frontier_agents_drive_a_gymnasium_vector_env(test_scene):
    import gymnasium as gym

    from agents.env_factory import EnvSpec, make_env
    from agents.scripted import FrontierAgent

    spec = EnvSpec(image_size=32, max_episode_steps=6)
    venv = gym.vector.SyncVectorEnv([lambda: make_env(spec) for _ in range(2)])
    try:
        obs, infos = venv.reset(seed=[0, 1], options={"scene": test_scene})
        agents = VectorAgents(lambda i: FrontierAgent(seed=i), n=2, seed=0)
        first = infos["explored_area_m2"].copy()
        dones = None
        for _ in range(6):
            actions = agents.act(obs, infos, dones)
            assert actions.shape == (2,) and venv.action_space.contains(actions)
            obs, _, terminated, truncated, infos = venv.step(actions)
            dones = terminated | truncated
        assert dones.all()  # 6-step episodes ended together; the agents reset at the next act
        assert agents._episodes.tolist() == [0, 0]
        agents.act(obs, infos, dones)
        assert agents._episodes.tolist() == [1, 1]
        assert np.all(first > 0)
    finally:
        venv.close()
