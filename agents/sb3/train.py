"""Train an SB3 policy on ``GPOcc/Explore-v0``: ``MultiInputPolicy`` + :class:`ExploreFeaturesExtractor`.

A run folder holds ``train_config.json`` (the full :class:`PolicyTrainConfig`, so that evaluation rebuilds
the same env), ``policy.pt`` + ``policy.json`` (final policy, weights only: what evaluation and
``--resume`` load without trusting a pickle; :mod:`agents.sb3.policy_io`), ``model.zip`` (the same
as SB3 saves it, for SB3's own tools), ``checkpoints/`` (every ``checkpoint_freq`` steps, both
forms), ``best/`` (best evaluation on the held-out scenes: ``best_model.zip``, ``policy.pt``),
``tb/`` (TensorBoard), ``monitor/`` (episode returns) and ``summary.json`` (steps, wall time, env
steps per second). Every file is written atomically (:mod:`gpocc_env.core.files`). A run that fails
before it saved any policy removes the ``train_config.json`` and ``monitor/`` it created.
"""

from __future__ import annotations

import json
import logging
import shutil
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.env_factory import make_vec_env
from agents.sb3.algorithms import ON_POLICY, algorithm_class
from agents.sb3.config import CONFIG_FILE, PolicyTrainConfig
from agents.sb3.features import ExploreFeaturesExtractor
from agents.sb3.free_running import free_running
from agents.sb3.policy_io import POLICY_FILE, load_policy_into, load_sb3_zip, save_policy
from gpocc_env.core.files import atomic_path, atomic_write_text
from gpocc_env.core.threads import torch_threads

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainResult:
    """Attributes:
    model_path: The final saved model as SB3 saves it (``output_dir/model.zip``; loading it needs trust).
    policy_path: The final policy, weights only (``output_dir/policy.pt``, with ``policy.json``).
    timesteps: The model's env-step counter at the end (includes a resumed run's steps).
    trained_steps: Env steps trained in this call.
    seconds: Wall time of ``learn`` (callbacks included).
    steps_per_s: ``trained_steps / seconds``.
    """

    model_path: Path
    policy_path: Path
    timesteps: int
    trained_steps: int
    seconds: float
    steps_per_s: float


def policy_kwargs(config: PolicyTrainConfig) -> dict[str, Any]:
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


def _update_threads_callback(rollout_threads: int, update_threads: int) -> Any:
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    class UpdateThreads(BaseCallback):
        """``update_threads`` torch threads for the update after each rollout, ``rollout_threads`` during one.

        The workers of a synchronous vector env wait while the learner updates, so the update may use
        their cores; during the rollout the learner's batch inference is fastest on one thread.
        """

        def _on_rollout_start(self) -> None:
            torch.set_num_threads(rollout_threads)

        def _on_rollout_end(self) -> None:
            torch.set_num_threads(update_threads)

        def _on_step(self) -> bool:
            return True

    return UpdateThreads()


def save_model(model: Any, path: Path) -> Path:
    """``model.save`` to ``path`` (a ``.zip``) atomically, and its weights-only policy beside it.

    The policy goes to ``policy.pt`` for ``model.zip`` / ``best_model.zip`` and to ``<stem>.pt``
    for any other name (``model_64_steps.pt``).
    """
    with atomic_path(path) as tmp:
        model.save(str(tmp))
    stem = path.stem
    save_policy(model, path.with_name(POLICY_FILE if stem in ("model", "best_model") else f"{stem}.pt"))
    return path


def _policy_callbacks() -> tuple[type, type]:
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

    class Checkpoint(CheckpointCallback):
        """SB3's checkpoints, written atomically, each with its weights-only policy."""

        def _on_step(self) -> bool:
            if self.n_calls % self.save_freq == 0:
                save_model(self.model, Path(self._checkpoint_path(extension="zip")))
                if self.verbose >= 2:
                    logger.info("saved checkpoint at %d steps", self.num_timesteps)
            return True

    class SaveBestPolicy(BaseCallback):
        """Called by ``EvalCallback`` on a new best: the weights-only policy beside ``best_model.zip``."""

        def __init__(self, folder: Path) -> None:
            super().__init__()
            self.folder = folder

        def _on_step(self) -> bool:
            save_policy(self.model, self.folder / POLICY_FILE)
            return True

    return Checkpoint, SaveBestPolicy


def _callbacks(config: PolicyTrainConfig, out: Path) -> list[Any]:
    from dataclasses import replace

    from stable_baselines3.common.callbacks import EvalCallback

    Checkpoint, SaveBestPolicy = _policy_callbacks()

    callbacks: list[Any] = []
    if config.update_threads is not None:
        import torch

        callbacks.append(_update_threads_callback(torch.get_num_threads(), config.update_threads))
    if config.time_limit_s is not None:
        callbacks.append(_time_limit_callback(config.time_limit_s))
    per_call = max(config.n_envs, 1)  # callbacks count vector steps, the config counts env steps
    if config.checkpoint_freq:
        callbacks.append(
            Checkpoint(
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
                callback_on_new_best=SaveBestPolicy(out / "best"),
            )
        )
    return callbacks


def train_policy(config: PolicyTrainConfig, callbacks: list[Any] | None = None) -> TrainResult:
    """Train (or resume) a policy as ``config`` says and save it; see the module docstring for the outputs.

    Args:
        config: The run.
        callbacks: Extra SB3 callbacks, after the run's own (time limit, checkpoints, evaluation).
    """
    with torch_threads(config.torch_threads):  # the caller's process gets its count back
        return _train(config, list(callbacks or []))


def _train(config: PolicyTrainConfig, extra_callbacks: list[Any]) -> TrainResult:
    out = Path(config.output_dir)
    algo = algorithm_class(config.algo)  # an unknown name fails before anything is written
    created = [p for p in (out, out / CONFIG_FILE, out / "monitor") if not p.exists()]
    out.mkdir(parents=True, exist_ok=True)
    try:
        return _train_in(config, algo, out, extra_callbacks)
    except BaseException:
        _remove_unsaved_run(out, created)
        raise


def _remove_unsaved_run(out: Path, created: list[Path]) -> None:
    """After a failure: remove what this call created, unless a policy was saved (a checkpoint needs its config)."""
    saved = [p for p in out.rglob("*.pt") if p.is_file()]
    if saved:
        logger.warning("training failed; keeping %s: it holds %d saved policies", out, len(saved))
        return
    for path in reversed(created):  # the files before their folder
        if path.is_dir() and path != out:
            shutil.rmtree(path, ignore_errors=True)
        elif path.is_file():
            path.unlink(missing_ok=True)
    if out in created and out.is_dir() and not any(out.iterdir()):
        out.rmdir()


def _train_in(config: PolicyTrainConfig, algo: type, out: Path, extra_callbacks: list[Any]) -> TrainResult:
    config.save_json(out / CONFIG_FILE)
    (out / "monitor").mkdir(exist_ok=True)
    venv = make_vec_env(
        config.env, config.train_scenes, config.n_envs, config.seed, config.vec_env, str(out / "monitor")
    )
    if config.vec_env == "free_running":
        algo = free_running(algo)
    tb = str(out / "tb") if config.tensorboard else None
    try:
        if config.resume is not None and Path(config.resume).suffix.lower() == ".zip":
            logger.info("resuming from %s", config.resume)
            model = load_sb3_zip(
                algo, config.resume, config.trust_pickle, env=venv, device=config.device, tensorboard_log=tb
            )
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
            if config.resume is not None:
                logger.info("resuming from %s", config.resume)
                load_policy_into(model, config.resume)
        start_steps = int(model.num_timesteps)
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            # The evaluation env is in-process on purpose (one episode at a time needs no worker);
            # SB3's EvalCallback warns whenever its type differs from the training env's.
            warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
            model.learn(
                total_timesteps=config.total_timesteps,
                callback=_callbacks(config, out) + extra_callbacks,
                tb_log_name=config.algo.lower(),
                reset_num_timesteps=config.resume is None,
                progress_bar=config.progress_bar,
            )
        seconds = time.perf_counter() - t0
        path = save_model(model, out / "model.zip")
    finally:
        venv.close()
    trained = int(model.num_timesteps) - start_steps
    result = TrainResult(
        path, out / POLICY_FILE, int(model.num_timesteps), trained, seconds, trained / max(seconds, 1e-9)
    )
    summary = {
        "algo": config.algo,
        "timesteps": result.timesteps,
        "trained_steps": trained,
        "seconds": seconds,
        "steps_per_s": result.steps_per_s,
        "n_envs": config.n_envs,
    }
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2))
    logger.info(
        "trained %d steps in %.0f s (%.1f env steps/s) -> %s", trained, seconds, result.steps_per_s, path
    )
    return result
