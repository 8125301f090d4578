"""Shared fixtures of the agents tests: one bundled scene and one small env for the whole session."""

from __future__ import annotations

import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import pytest

from agents.env_factory import EnvSpec, make_env

TEST_SCENE = "two_room"  # bundled: a living room and a bedroom joined by a door, 49 m^2


@pytest.fixture(autouse=True)
def _sb3_logs_in_tmp_path(tmp_path, monkeypatch):
    """SB3 writes a logger folder for every learn() without a log dir: keep it out of /tmp."""
    monkeypatch.setenv("SB3_LOGDIR", str(tmp_path / "sb3_logs"))


@pytest.fixture(scope="session")
def test_scene():
    from gpocc_env.scenes import list_bundled_scenes, load_bundled_scene

    if TEST_SCENE in list_bundled_scenes():
        return load_bundled_scene(TEST_SCENE)
    from agents.env_factory import split_scene

    return split_scene("val", 1)  # the bundled scenes are missing: a procedural one of similar size


@pytest.fixture(scope="session")
def explore_env():
    """64 px images, oracle mapper, episodes long enough for every test."""
    env = make_env(EnvSpec(image_size=64, max_episode_steps=2000))
    yield env
    env.close()


def run_agent(env, scene, agent, steps: int, seed: int = 0):
    """Run ``agent`` for ``steps`` steps from a seeded reset; returns (first info, last info)."""
    agent.reset(seed=seed)
    options = dict(agent.reset_options() or {})
    options["scene"] = scene
    obs, info = env.reset(seed=seed, options=options)
    first = info
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
        if terminated or truncated:
            break
    return first, info
