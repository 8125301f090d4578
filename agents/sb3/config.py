"""Typed configuration of SB3 training: the algorithm, its hyper-parameters, the env, scenes and logging.

Default hyper-parameters (PPO, chosen for a CPU budget of tens of thousands of steps on 64 px images):

| name | value | why |
| --- | --- | --- |
| ``n_steps`` | 256 per worker | short rollouts: many updates within a small budget |
| ``batch_size`` | 64 | |
| ``n_epochs`` | 10 | SB3 default; several passes make the most of few, slow env steps |
| ``learning_rate`` | 3e-4 | SB3 / Atari default |
| ``gamma`` | 0.99 | coverage gains arrive within tens of steps |
| ``gae_lambda`` | 0.95 | |
| ``clip_range`` | 0.2 | |
| ``ent_coef`` | 0.01 | keeps the 3-way action distribution from collapsing early |
| ``vf_coef`` / ``max_grad_norm`` | 0.5 / 0.5 | SB3 defaults |

Another algorithm by name (``algo="A2C"``, ``"DQN"``, ...) starts from SB3's own defaults; ``algo_kwargs``
replaces any of them.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.env_factory import VEC_ENV_KINDS, EnvSpec, ScenePoolSpec, VecEnvKind
from agents.sb3.algorithms import ON_POLICY
from agents.sb3.features import FeaturesConfig
from gpocc_env.core.config import StrictConfig, is_int
from gpocc_env.core.files import atomic_write_text

PPO_DEFAULTS: dict[str, Any] = {
    "n_steps": 256,
    "batch_size": 64,
    "n_epochs": 10,
    "learning_rate": 3e-4,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.01,
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
}
ALGO_DEFAULTS: dict[str, dict[str, Any]] = {"PPO": PPO_DEFAULTS}
CONFIG_FILE = "train_config.json"


@dataclass(frozen=True)
class PolicyTrainConfig(StrictConfig):
    """One training run.

    Attributes:
        algo: Name of a stable-baselines3 algorithm (``PPO``, ``A2C``, ``DQN``, ...); it must support
            ``Dict`` observations and the env's ``Discrete`` actions.
        total_timesteps: Env steps to train for (all workers together).
        time_limit_s: Stop (and save) once training has run this long, seconds; None: no limit.
        env: The env (images, observation keys, mapper, reward preset, episode length).
        train_scenes: Procedural training scenes (shared out among the workers).
        eval_scenes: Held-out scenes of :class:`~stable_baselines3.common.callbacks.EvalCallback`.
        n_envs: Parallel workers.
        vec_env: ``"subproc"`` (``SubprocVecEnv``: lockstep, the learner samples every step's actions),
            ``"dummy"`` (in-process; always for one worker) or ``"free_running"`` (PPO / A2C: each
            worker holds a copy of the policy and collects its rollout on its own, the update is the
            algorithm's; :mod:`agents.sb3.free_running`).
        seed: Seeds the algorithm, the envs and the scene draws.
        output_dir: Run folder: ``policy.pt`` + ``policy.json``, ``model.zip``, ``checkpoints/``, ``best/``,
            ``tb/``, ``monitor/``, the config.
        resume: A saved policy to continue from (its timestep counter continues): a weights-only
            ``policy.pt`` (:mod:`agents.sb3.policy_io`; the optimizer state continues, the
            hyper-parameters are this config's), or an SB3 ``.zip`` with ``trust_pickle``.
        trust_pickle: Allow ``resume`` to be an SB3 ``.zip``, whose pickled data runs code when loaded.
        eval_freq: Env steps between evaluations (0: no evaluation).
        eval_episodes: Episodes per evaluation.
        eval_episode_steps: Episode length of the evaluation env.
        checkpoint_freq: Env steps between checkpoints (0: none).
        algo_kwargs: Replaces entries of the algorithm's defaults (:data:`ALGO_DEFAULTS`).
        features: Widths of :class:`~agents.sb3.features.ExploreFeaturesExtractor`.
        device: Torch device of the policy (``"cpu"``, ``"cuda"``, ``"auto"``).
        torch_threads: ``torch.set_num_threads`` for the learner process; None leaves torch's default.
            One thread is fastest for batch-1 rollout inference on a busy CPU (more threads spin-wait).
        update_threads: ``torch.set_num_threads`` for the learner while it updates the policy between
            rollouts (the workers wait then, so their cores are free); None: ``torch_threads``.
        tensorboard: Log to ``output_dir/tb``.
        progress_bar: Show SB3's progress bar.
    """

    algo: str = "PPO"
    total_timesteps: int = 30_000
    time_limit_s: float | None = None
    env: EnvSpec = field(default_factory=lambda: EnvSpec(max_episode_steps=250))
    train_scenes: ScenePoolSpec = field(default_factory=lambda: ScenePoolSpec(split="train", count=8))
    eval_scenes: ScenePoolSpec = field(default_factory=lambda: ScenePoolSpec(split="val", count=2))
    n_envs: int = 2
    vec_env: VecEnvKind = "subproc"
    seed: int = 0
    output_dir: str = "runs/ppo"
    resume: str | None = None
    trust_pickle: bool = False
    eval_freq: int = 10_000
    eval_episodes: int = 2
    eval_episode_steps: int = 250
    checkpoint_freq: int = 5_000
    algo_kwargs: Mapping[str, Any] | None = None
    features: FeaturesConfig = field(default_factory=FeaturesConfig)
    device: str = "cpu"
    torch_threads: int | None = 1
    update_threads: int | None = None
    tensorboard: bool = True
    progress_bar: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.algo, str) or not self.algo:
            raise ValueError(f"PolicyTrainConfig.algo must be an SB3 algorithm name, got {self.algo!r}")
        for name in ("total_timesteps", "n_envs", "eval_episodes", "eval_episode_steps"):
            v = getattr(self, name)
            if not (is_int(v) and v > 0):
                raise ValueError(f"PolicyTrainConfig.{name} must be a positive int, got {v!r}")
        for name in ("eval_freq", "checkpoint_freq"):
            v = getattr(self, name)
            if not (is_int(v) and v >= 0):
                raise ValueError(f"PolicyTrainConfig.{name} must be an int >= 0, got {v!r}")
        if self.time_limit_s is not None and not self.time_limit_s > 0:
            raise ValueError(
                f"PolicyTrainConfig.time_limit_s must be positive or None, got {self.time_limit_s!r}"
            )
        for name in ("torch_threads", "update_threads"):
            v = getattr(self, name)
            if v is not None and not (is_int(v) and v > 0):
                raise ValueError(f"PolicyTrainConfig.{name} must be a positive int or None, got {v!r}")
        if self.vec_env not in VEC_ENV_KINDS:
            raise ValueError(
                f"PolicyTrainConfig.vec_env must be one of {list(VEC_ENV_KINDS)}, got {self.vec_env!r}"
            )
        if self.vec_env == "free_running" and self.algo not in ON_POLICY:
            raise ValueError(
                f"PolicyTrainConfig.vec_env='free_running' collects for on-policy algorithms {ON_POLICY}, not {self.algo!r}"
            )
        if self.algo_kwargs is not None and not isinstance(self.algo_kwargs, Mapping):
            raise TypeError(
                f"PolicyTrainConfig.algo_kwargs must be a mapping or None, got {type(self.algo_kwargs)}"
            )
        if not isinstance(self.trust_pickle, bool):
            raise ValueError(f"PolicyTrainConfig.trust_pickle must be a bool, got {self.trust_pickle!r}")
        if self.resume is not None and not Path(self.resume).is_file():
            raise FileNotFoundError(f"PolicyTrainConfig.resume: no saved policy at {self.resume!r}")
        if self.resume is not None and Path(self.resume).suffix.lower() == ".zip" and not self.trust_pickle:
            from agents.sb3.policy_io import untrusted_zip_error

            raise untrusted_zip_error(Path(self.resume))

    def hyperparameters(self) -> dict[str, Any]:
        """The algorithm's keyword arguments: its defaults here, then ``algo_kwargs``."""
        params = dict(ALGO_DEFAULTS.get(self.algo, {}))
        params.update(dict(self.algo_kwargs or {}))
        return params

    def save_json(self, path: str | Path) -> None:
        data = self.to_dict()
        data["algo_kwargs"] = dict(self.algo_kwargs or {})
        atomic_write_text(path, json.dumps(data, indent=2, default=list))

    @classmethod
    def load_json(cls, path: str | Path) -> PolicyTrainConfig:
        """The config a run saved (``output_dir/train_config.json``)."""
        data = json.loads(Path(path).read_text())
        data["env"]["observation_keys"] = tuple(data["env"]["observation_keys"])
        data["resume"] = None  # the resumed-from file need not exist any more
        data["trust_pickle"] = False  # trust is given per call, not inherited from a config file
        return cls.from_dict(data)


def train_config_path(policy_path: str | Path) -> Path | None:
    """The ``train_config.json`` of the run that saved the policy at ``policy_path``, or None.

    A run keeps it in its folder, beside ``policy.pt``; the policies of ``best/`` and
    ``checkpoints/`` find it one folder up.
    """
    path = Path(policy_path)
    for folder in (path.parent, path.parent.parent):
        if (folder / CONFIG_FILE).is_file():
            return folder / CONFIG_FILE
    return None
