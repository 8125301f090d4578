"""A PPO smoke run of a few hundred steps trains, saves, resumes, loads and evaluates (one test: training is the cost)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.env_factory import EnvSpec, ScenePoolSpec
from agents.evaluation import PolicyEvalConfig, run_scripted_eval
from agents.sb3.algorithms import algorithm_class
from agents.sb3.config import PolicyTrainConfig
from agents.sb3.policy_agent import PolicyAgent
from agents.sb3.policy_io import load_policy
from agents.sb3.train import train_policy


def _config(tmp_path, **changes) -> PolicyTrainConfig:
    base = PolicyTrainConfig(
        total_timesteps=128,
        env=EnvSpec(image_size=32, max_episode_steps=48),
        train_scenes=ScenePoolSpec(split="val", count=1, first=1),
        eval_scenes=ScenePoolSpec(split="val", count=1, first=1),
        n_envs=1,
        eval_freq=64,
        eval_episodes=1,
        eval_episode_steps=8,
        checkpoint_freq=64,
        output_dir=str(tmp_path / "run"),
        algo_kwargs={"n_steps": 64, "batch_size": 32, "n_epochs": 2},
        tensorboard=True,
    )
    return base.replace(**changes)


def test_ppo_trains_saves_resumes_loads_and_evaluates(tmp_path):
    config = _config(tmp_path)
    result = train_policy(config)
    run = tmp_path / "run"
    assert result.model_path.is_file() and result.policy_path == run / "policy.pt" and result.timesteps == 128
    assert (run / "policy.json").is_file()
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == [
        "model_128_steps.json",
        "model_128_steps.pt",
        "model_128_steps.zip",
        "model_64_steps.json",
        "model_64_steps.pt",
        "model_64_steps.zip",
    ]
    assert (run / "best" / "best_model.zip").is_file() and (run / "best" / "policy.pt").is_file()
    assert not [p for p in run.rglob("*.tmp*")]  # every file was written through a temporary one
    assert any((run / "tb").rglob("events.out.tfevents*"))
    assert json.loads((run / "summary.json").read_text())["trained_steps"] == 128
    assert PolicyTrainConfig.load_json(run / "train_config.json").env == config.env

    first = algorithm_class("PPO").load(str(result.model_path))  # our own file: trusted
    before = [p.detach().clone() for p in first.policy.parameters()]
    weights, _ = load_policy(result.policy_path)  # the weights-only copy holds the same policy
    for a, b in zip(weights.parameters(), before, strict=True):
        np.testing.assert_array_equal(a.detach().numpy(), b.numpy())
    resumed = train_policy(config.replace(resume=str(result.policy_path), total_timesteps=64, eval_freq=0))
    assert resumed.timesteps == 192
    after = load_policy(resumed.policy_path)[0].parameters()
    assert any(not np.allclose(a.detach().numpy(), b.numpy()) for a, b in zip(after, before, strict=True))

    agent = PolicyAgent.load(resumed.policy_path)
    assert agent.train_config is not None and agent.train_config.env.image_size == 32
    results = run_scripted_eval(
        {"ppo": lambda seed: agent},
        PolicyEvalConfig(scenes=1, first_scene=1, episodes=1, steps=6, image_size=32, metric_every=0),
    )
    (rec,) = results.records
    assert len(rec.area_m2) == 7 and rec.area_m2[-1] >= rec.area_m2[0]
    assert 0.0 <= rec.final_iou <= 1.0

    # A policy trained on 32 px images refuses 64 px ones with a clear message.
    obs = {k: np.zeros(s.shape, s.dtype) for k, s in agent.space.items()}
    obs["rgb"] = np.zeros((64, 64, 3), np.uint8)
    with pytest.raises(ValueError, match="image size"):
        agent.act(obs, {})


def test_unknown_algorithm_and_bad_config_are_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown stable-baselines3 algorithm"):
        algorithm_class("NotAnAlgo")
    with pytest.raises(ValueError, match="total_timesteps"):
        PolicyTrainConfig(total_timesteps=0)
    with pytest.raises(ValueError, match="unknown key"):
        PolicyTrainConfig.from_dict({"n_env": 2})
    with pytest.raises(FileNotFoundError, match="resume"):
        PolicyTrainConfig(resume=str(tmp_path / "missing.zip"))


def test_a_failed_run_removes_the_files_it_created(tmp_path):
    config = _config(tmp_path, algo_kwargs={"n_stepz": 64}, eval_freq=0, checkpoint_freq=0)
    with pytest.raises(TypeError, match="n_stepz"):
        train_policy(config)  # fails after the config and the monitor folder were written
    assert not (tmp_path / "run").exists()
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "notes.txt").write_text("mine")
    with pytest.raises(TypeError, match="n_stepz"):
        train_policy(config)
    assert [p.name for p in (tmp_path / "run").iterdir()] == ["notes.txt"]  # what was there stays


def test_update_threads_apply_to_the_update_only(tmp_path, monkeypatch):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    seen: dict[str, set[int]] = {"rollout": set(), "update": set()}
    original = PPO.train

    def recording_train(self):
        seen["update"].add(torch.get_num_threads())
        return original(self)

    class RolloutThreads(BaseCallback):
        def _on_step(self) -> bool:
            seen["rollout"].add(torch.get_num_threads())
            return True

    monkeypatch.setattr(PPO, "train", recording_train)
    before = torch.get_num_threads()
    config = _config(
        tmp_path,
        total_timesteps=96,
        eval_freq=0,
        checkpoint_freq=0,
        tensorboard=False,
        algo_kwargs={"n_steps": 32, "batch_size": 32, "n_epochs": 1},
        torch_threads=1,
        update_threads=2,
    )
    train_policy(config, callbacks=[RolloutThreads()])
    assert seen == {"rollout": {1}, "update": {2}}
    assert torch.get_num_threads() == before  # the caller's setting comes back
    with pytest.raises(ValueError, match="update_threads"):
        PolicyTrainConfig(update_threads=0)
