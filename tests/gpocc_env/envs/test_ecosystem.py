"""Gymnasium / stable-baselines3 compatibility of every registered id: checkers, vector envs, PPO, video."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

from gpocc_env.envs import DRIVE_ENV_IDS, ENV_IDS
from tests.gpocc_env.agent.fake_scenes import box_room
from tests.gpocc_env.envs.conftest import small_kwargs


def _ours(caught) -> list[str]:
    """Warnings from our code or the checkers (not third-party deprecations)."""
    return [
        f"{w.filename}: {w.message}"
        for w in caught
        if any(s in w.filename for s in ("gpocc_env", "gymnasium", "stable_baselines3"))
    ]


def test_all_ids_registered():
    import gpocc_env  # noqa: F401

    for env_id in ("GPOcc/Explore-v0", "GPOcc/ExploreMultiView-v0", "GPOcc/ExploreContinuous-v0"):
        assert env_id in gym.registry and gym.registry[env_id].max_episode_steps == 500
    assert set(ENV_IDS) | set(DRIVE_ENV_IDS) == {k for k in gym.registry if k.startswith("GPOcc/")}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, render_mode="rgb_array", **small_kwargs())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=False)
    assert _ours(caught) == []
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_check_env(env_id):
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(env_id, **small_kwargs())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, warn=True)
    assert _ours(caught) == []
    env.close()


def _make_small(env_id: str = "GPOcc/Explore-v0"):
    def thunk():
        import gpocc_env  # noqa: F401  (the worker registers the ids itself)

        return gym.make(
            env_id, scene=box_room(size=(5.0, 4.0), divider=True), camera={"width": 64, "height": 64}
        )

    return thunk


def test_async_vector_env_steps():
    envs = gym.vector.AsyncVectorEnv([_make_small(), _make_small()])
    try:
        obs, _ = envs.reset(seed=[1, 2])
        assert obs["rgb"].shape == (2, 64, 64, 3)
        for _ in range(3):
            obs, rew, *_ = envs.step(np.array([0, 1]))
        assert obs["map"].shape == (2, 64, 64, 3) and rew.shape == (2,)
        assert not np.array_equal(obs["rgb"][0], obs["rgb"][1])
    finally:
        envs.close()


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    envs = gym.make_vec("GPOcc/Explore-v0", num_envs=2, vectorization_mode=mode, **small_kwargs())
    obs, _ = envs.reset(seed=0)
    obs, *_ = envs.step(np.array([0, 2]))
    assert obs["pose"].shape == (2, 4)
    envs.close()


def test_sb3_subproc_vec_env_steps():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # fork: fast to start; the workers still build their own renderer at their first reset.
    venv = SubprocVecEnv([_make_small(), _make_small()], start_method="fork")
    try:
        venv.seed(0)
        obs = venv.reset()
        assert obs["rgb"].shape == (2, 64, 64, 3)
        for _ in range(3):
            obs, rew, _done, info = venv.step(np.array([0, 1]))
        assert rew.shape == (2,) and "explored_area_m2" in info[0]
    finally:
        venv.close()


def test_ppo_multi_input_policy_starts():
    from stable_baselines3 import PPO
    from stable_baselines3.common.preprocessing import is_image_space

    env = gym.make("GPOcc/Explore-v0", **small_kwargs())
    model = PPO("MultiInputPolicy", env, n_steps=8, batch_size=8, n_epochs=1, seed=0, device="cpu", verbose=0)
    extractors = model.policy.features_extractor.extractors
    # Every default key is what SB3 takes it for: images to its CNN, vectors flattened (a few inputs each).
    assert {k for k, s in model.observation_space.spaces.items() if is_image_space(s)} == {"rgb", "map"}
    assert type(extractors["rgb"]).__name__ == "NatureCNN" and type(extractors["map"]).__name__ == "NatureCNN"
    assert model.policy.features_extractor.features_dim < 1024  # no per-pixel MLP input
    model.learn(total_timesteps=8)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(int(action))
    env.close()


def test_record_video(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(
        gym.make("GPOcc/Explore-v0", render_mode="rgb_array", **small_kwargs()),
        str(tmp_path / "videos"),
        episode_trigger=lambda ep: True,
        disable_logger=True,
    )
    env.reset(seed=0)
    for _ in range(5):
        env.step(0)
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 0


def test_depth_on_request_goes_through_the_image_cnn_of_our_extractor():
    from stable_baselines3 import PPO

    from agents.sb3.features import ExploreFeaturesExtractor

    keys = ("rgb", "depth", "pose", "map", "coverage")
    env = gym.make("GPOcc/Explore-v0", **small_kwargs(observation={"keys": keys}))
    assert env.observation_space["depth"].dtype == np.float32  # metres, as before
    model = PPO(
        "MultiInputPolicy",
        env,
        policy_kwargs={"features_extractor_class": ExploreFeaturesExtractor},
        n_steps=8,
        batch_size=8,
        n_epochs=1,
        device="cpu",
    )
    ext = model.policy.features_extractor
    assert ext.image_keys == ["depth", "rgb"] and ext.depth_scale == {"depth": 10.0}
    assert ext.image_cnn[0].in_channels == 4  # depth stacked with rgb, not flattened
    model.learn(total_timesteps=8)
    env.close()
