"""Free-running rollouts (agents/sb3/free_running.py): the same buffer as SB3's lockstep collection, and a PPO run."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from agents.env_factory import EnvSpec, ScenePoolSpec
from agents.sb3.config import PolicyTrainConfig
from agents.sb3.free_running import FreeRunningVecEnv, free_running
from agents.sb3.policy_io import load_policy
from agents.sb3.train import train_policy

N_STEPS = 24


def _cartpole() -> gym.Env:
    # 7-step episodes: each worker's segment crosses several time-limit truncations (bootstrapped).
    return Monitor(gym.make("CartPole-v1", max_episode_steps=7))


def _model(env, seed: int = 3):
    return PPO("MlpPolicy", env, n_steps=N_STEPS, batch_size=24, n_epochs=1, seed=seed, gamma=0.9)


def _sure_actions(model) -> None:
    """Logits that make the sampled action certain (always "left"), so both collections walk alike."""
    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.copy_(torch.tensor([60.0, -60.0]))


def _filled_buffer(model, env):
    model._setup_learn(N_STEPS, callback=None)  # resets the env, as learn() does
    callback = model._init_callback(None)
    assert model.collect_rollouts(env, callback, model.rollout_buffer, N_STEPS)
    return model.rollout_buffer


def test_the_buffer_equals_sb3s_lockstep_collection_for_a_certain_policy():
    ref_env = DummyVecEnv([_cartpole, _cartpole])
    ref = _model(ref_env)
    _sure_actions(ref)
    ref_env.seed(11)  # after the algorithm seeded its env
    free_env = FreeRunningVecEnv([_cartpole, _cartpole])
    try:
        model = free_running(PPO)(
            "MlpPolicy", free_env, n_steps=N_STEPS, batch_size=24, n_epochs=1, seed=5, gamma=0.9
        )
        free_env.seed(11)
        model.policy.load_state_dict(ref.policy.state_dict())  # another init seed: the weights travel
        want, got = _filled_buffer(ref, ref_env), _filled_buffer(model, free_env)
        assert float(want.episode_starts[1:].sum()) >= 4  # several episodes, truncated ones among them
        for name in ("observations", "actions", "episode_starts"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
        for name in ("rewards", "values", "log_probs", "returns", "advantages"):
            np.testing.assert_allclose(
                getattr(got, name), getattr(want, name), rtol=1e-5, atol=1e-5, err_msg=name
            )
        assert model.num_timesteps == ref.num_timesteps == 2 * N_STEPS
        assert (
            len(model.ep_info_buffer) == len(ref.ep_info_buffer) > 0
        )  # Monitor's episodes reach the learner
        assert type(model).__name__ == "PPO"  # saved files name the algorithm
    finally:
        free_env.close()


def test_workers_sample_with_the_learners_weights_and_their_own_generators():
    env = FreeRunningVecEnv([_cartpole, _cartpole])
    try:
        env.seed(2)
        model = free_running(PPO)("MlpPolicy", env, n_steps=N_STEPS, batch_size=24, n_epochs=1, seed=1)
        buf = _filled_buffer(model, env)
        obs = torch.as_tensor(buf.observations.reshape(-1, 4))
        actions = torch.as_tensor(buf.actions.reshape(-1))
        with torch.no_grad():
            values, log_prob, _ = model.policy.evaluate_actions(obs, actions)
        np.testing.assert_allclose(values.numpy().ravel(), buf.values.ravel(), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(log_prob.numpy(), buf.log_probs.ravel(), rtol=1e-5, atol=1e-5)
        assert not np.array_equal(buf.actions[:, 0], buf.actions[:, 1])  # the two workers' draws differ
        # the VecEnv side: attributes and methods reach the workers' envs
        assert env.get_attr("spec")[0].id == "CartPole-v1"
        assert env.env_is_wrapped(Monitor) == [True, True]
    finally:
        env.close()


def _broken() -> gym.Env:
    raise FileNotFoundError("no scene here")


def test_an_error_in_a_worker_reaches_the_learner_and_off_policy_algorithms_are_refused():
    with pytest.raises(FileNotFoundError, match="no scene here"):
        FreeRunningVecEnv([_broken])
    env = FreeRunningVecEnv([_cartpole])
    try:
        with pytest.raises(AttributeError):
            env.env_method("no_such_method")
        with pytest.raises(RuntimeError, match="set_policy"):
            env.collect({}, 4, 0.99, [0])
    finally:
        env.close()
    from stable_baselines3 import DQN

    with pytest.raises(ValueError, match="on-policy"):
        free_running(DQN)
    with pytest.raises(ValueError, match="on-policy algorithms"):
        PolicyTrainConfig(algo="DQN", vec_env="free_running")


def test_train_policy_with_free_running_workers_trains_and_saves_a_ppo_policy(tmp_path):
    config = PolicyTrainConfig(
        total_timesteps=64,
        env=EnvSpec(image_size=32, max_episode_steps=20),
        train_scenes=ScenePoolSpec(split="val", count=2, first=1),
        n_envs=2,
        vec_env="free_running",
        eval_freq=0,
        checkpoint_freq=32,
        output_dir=str(tmp_path / "run"),
        algo_kwargs={"n_steps": 16, "batch_size": 16, "n_epochs": 1},
        tensorboard=False,
    )
    result = train_policy(config)
    assert result.timesteps == 64
    _, meta = load_policy(result.policy_path)
    assert meta["algo"] == "PPO"
    assert (tmp_path / "run" / "checkpoints" / "model_64_steps.pt").is_file()
    monitors = sorted((tmp_path / "run" / "monitor").glob("worker_*.monitor.csv"))
    assert len(monitors) == 2 and all(
        len(p.read_text().splitlines()) >= 3 for p in monitors
    )  # header + episodes
