"""Train an SB3 policy on ``GPOcc/Explore-v0``: ``MultiInputPolicy`` + :class:`ExploreFeaturesExtractor`.

A run folder holds ``train_config.json`` (the full :class:`TrainConfig`, so that evaluation rebuilds
the same env), ``model.zip`` (final policy), ``checkpoints/`` (every ``checkpoint_freq`` steps),
``best/best_model.zip`` (best evaluation on the held-out scenes), ``tb/`` (TensorBoard),
``monitor/`` (episode returns) and ``summary.json`` (steps, wall time, env steps per second).
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.env_factory import make_vec_env
from agents.sb3.config import CONFIG_FILE, TrainConfig
from agents.sb3.features import ExploreFeaturesExtractor

logger = logging.getLogger(__name__)

ON_POLICY = ("PPO", "A2C")


@dataclass(frozen=True)
class TrainResult:
    """Attributes:
    model_path: The final saved model (``output_dir/model.zip``).
    timesteps: The model's env-step counter at the end (includes a resumed run's steps).
    trained_steps: Env steps trained in this call.
    seconds: Wall time of ``learn`` (callbacks included).
    steps_per_s: ``trained_steps / seconds``.
    """

    model_path: Path
    timesteps: int
    trained_steps: int
    seconds: float
    steps_per_s: float


def algorithm_class(name: str) -> type:
    """The stable-baselines3 algorithm class called ``name`` (``PPO``, ``A2C``, ``DQN``, ``SAC``, ...)."""
    import stable_baselines3

    cls = getattr(stable_baselines3, name, None)
    if not isinstance(cls, type):
        known = [n for n in ("A2C", "DDPG", "DQN", "PPO", "SAC", "TD3") if hasattr(stable_baselines3, n)]
        raise ValueError(f"unknown stable-baselines3 algorithm {name!r}; available: {known}")
    return cls


def policy_kwargs(config: TrainConfig) -> dict[str, Any]:
    kwargs: dict[str, Any] = {
        "features_extractor_class": ExploreFeaturesExtractor,
        "features_extractor_kwargs": {"config": config.features},
    }
    if config.algo in ON_POLICY:
        kwargs["net_arch"] = {"pi": [64], "vf": [64]}
    return kwargs


def _time_limit_callback(seconds: float) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class StopOnTimeLimit(BaseCallback):
        """Ends ``learn`` once ``seconds`` of wall time have passed (checked every vector step)."""

        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            if time.perf_counter() - self.t0 < seconds:
                return True
            logger.info("time limit of %.0f s reached at %d steps", seconds, self.num_timesteps)
            return False

    return StopOnTimeLimit()


def _callbacks(config: TrainConfig, out: Path) -> list[Any]:
    from dataclasses import replace

    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback

    callbacks: list[Any] = []
    if config.time_limit_s is not None:
        callbacks.append(_time_limit_callback(config.time_limit_s))
    per_call = max(config.n_envs, 1)  # callbacks count vector steps, the config counts env steps
    if config.checkpoint_freq:
        callbacks.append(
            CheckpointCallback(
                save_freq=max(config.checkpoint_freq // per_call, 1),
                save_path=str(out / "checkpoints"),
                name_prefix="model",
            )
        )
    if config.eval_freq:
        eval_spec = replace(config.env, max_episode_steps=config.eval_episode_steps)
        eval_env = make_vec_env(eval_spec, config.eval_scenes, 1, config.seed + 10_000, vec_env="dummy")
        callbacks.append(
            EvalCallback(
                eval_env,
                n_eval_episodes=config.eval_episodes,
                eval_freq=max(config.eval_freq // per_call, 1),
                best_model_save_path=str(out / "best"),
                log_path=str(out / "eval"),
                deterministic=True,
            )
        )
    return callbacks


def train_policy(config: TrainConfig, callbacks: list[Any] | None = None) -> TrainResult:
    """Train (or resume) a policy as ``config`` says and save it; see the module docstring for the outputs.

    Args:
        config: The run.
        callbacks: Extra SB3 callbacks, after the run's own (time limit, checkpoints, evaluation).
    """
    import torch

    threads = torch.get_num_threads()
    if config.torch_threads is not None:
        torch.set_num_threads(config.torch_threads)
    try:
        return _train(config, list(callbacks or []))
    finally:
        torch.set_num_threads(threads)  # leave the caller's process as it was


def _train(config: TrainConfig, extra_callbacks: list[Any]) -> TrainResult:
    out = Path(config.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    config.save_json(out / CONFIG_FILE)
    (out / "monitor").mkdir(exist_ok=True)
    algo = algorithm_class(config.algo)
    venv = make_vec_env(
        config.env, config.train_scenes, config.n_envs, config.seed, config.vec_env, str(out / "monitor")
    )
    tb = str(out / "tb") if config.tensorboard else None
    try:
        if config.resume is not None:
            logger.info("resuming from %s", config.resume)
            model = algo.load(config.resume, env=venv, device=config.device, tensorboard_log=tb)
        else:
            model = algo(
                "MultiInputPolicy",
                venv,
                policy_kwargs=policy_kwargs(config),
                seed=config.seed,
                device=config.device,
                tensorboard_log=tb,
                verbose=0,
                **config.hyperparameters(),
            )
        start_steps = int(model.num_timesteps)
        t0 = time.perf_counter()
        model.learn(
            total_timesteps=config.total_timesteps,
            callback=_callbacks(config, out) + extra_callbacks,
            tb_log_name=config.algo.lower(),
            reset_num_timesteps=config.resume is None,
            progress_bar=config.progress_bar,
        )
        seconds = time.perf_counter() - t0
        path = out / "model.zip"
        model.save(str(path))
    finally:
        venv.close()
    trained = int(model.num_timesteps) - start_steps
    result = TrainResult(path, int(model.num_timesteps), trained, seconds, trained / max(seconds, 1e-9))
    summary = {
        "algo": config.algo,
        "timesteps": result.timesteps,
        "trained_steps": trained,
        "seconds": seconds,
        "steps_per_s": result.steps_per_s,
        "n_envs": config.n_envs,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    logger.info(
        "trained %d steps in %.0f s (%.1f env steps/s) -> %s", trained, seconds, result.steps_per_s, path
    )
    return result
