"""How the agents package builds its exploration envs: one typed spec, scene pools, vector envs.

Every consumer (scripted evaluation, SB3 training, SB3 evaluation, the benchmarks) builds its env
from an :class:`EnvSpec`, so a policy is always evaluated on the observation space it was trained on.
Scenes come from explicit pools of split indices (:class:`ScenePool`): the env keeps a few scenes'
ground truth and renderer cached, so cycling a small pool keeps resets at about a second instead of
the several seconds a fresh procedural scene costs (generation, voxelisation, navigation grid).
"""

from __future__ import annotations

import math
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import gymnasium as gym
import numpy as np

import gpocc_env  # noqa: F401  (registers the env ids)
from gpocc_env.core.config import StrictConfig, is_int, is_number
from gpocc_env.core.threads import one_thread_children
from gpocc_env.mappers.registry import mapper_names
from gpocc_env.scenes.cache import SceneCache
from perception.default_checkpoint import DEFAULT_CHECKPOINT

RewardPreset = Literal["coverage", "occupancy", "both", "embodied", "all"]
#: How a vector env runs its workers: ``subproc`` (SB3's ``SubprocVecEnv``, lockstep), ``dummy`` (in
#: process) or ``free_running`` (worker processes that also hold a copy of the policy and collect
#: a rollout on their own: agents/sb3/free_running.py).
VecEnvKind = Literal["subproc", "dummy", "free_running"]
VEC_ENV_KINDS: tuple[str, ...] = ("subproc", "dummy", "free_running")
REWARD_PRESETS: tuple[str, ...] = typing.get_args(RewardPreset)
MapperChoice = str  # a name of gpocc_env.mappers.mapper_names() (the mapper registry)
Split = Literal["train", "val", "test"]
DEFAULT_GPOCC_CHECKPOINT = DEFAULT_CHECKPOINT


@dataclass(frozen=True)
class EnvSpec(StrictConfig):
    """The exploration env an agent runs in (turned into ``gymnasium.make`` kwargs by :meth:`make_kwargs`).

    Attributes:
        env_id: A registered id (``GPOcc/Explore-v0``, ``GPOcc/ExploreMultiView-v0``, ...); discrete motion.
        image_size: Width and height of the rendered images, pixels (64 keeps CPU training fast).
        observation_keys: Observation keys (``rgb, depth, pose, map, occupancy, coverage``).
        mapper: ``"oracle"`` or ``"gpocc"`` (the learned GPOcc++ mapper, needs ``mapper_checkpoint``).
        mapper_checkpoint: GPOcc++ checkpoint path (only with ``mapper="gpocc"``).
        mapper_image_size: Side the frames are resized to before the GPOcc++ model (the shipped
            checkpoints are trained on 128 px frames; a 64 px policy still sees 64 px); None: as rendered.
        mapper_keyframe_every: With ``mapper="gpocc"``: 0 (default) keeps the env's keyframe rule (a
            step is integrated when the camera moved >= 0.3 m or turned >= 45 deg); ``k >= 1``
            integrates every ``k``-th step of an episode, so that the workers of a vector env, whose
            fixed-length episodes run in lockstep, integrate on the same steps
            (``GPOccMapperConfig.keyframe_every``).
        reward: ``"coverage"`` (explored floor m^2), ``"occupancy"`` (gain of the mapper's scene IoU against
            the ground truth: a privileged, training-time signal), ``"both"``, ``"embodied"``
            (coverage + the gain of the mapper's IoU on the voxels observed so far, the figure the
            agents' evaluation reports; privileged too; meant for a learned mapper), or ``"all"`` (the
            three together: the scene-IoU term keeps a policy paid for the embodied IoU from raising
            it by seeing less, since unseen occupied voxels count against the scene IoU).
        coverage_weight: Reward per m^2 of newly explored floor (ANS uses 0.02; 1.0 keeps PPO's returns O(10)).
        occupancy_weight: Reward per unit gain of the scene-level IoU (IoU is 0..1 over the whole scene).
        embodied_weight: Reward per unit gain of the IoU on the observed voxels (``reward="embodied"`` or ``"all"``;
            the IoU falls by ~0.15 over a 500-step walk, so 100 makes it O(10) like the coverage).
        collision_penalty: Subtracted on a step whose forward motion was blocked.
        max_episode_steps: Episode length (Habitat exploration: 500).
        info_metrics: Put the mapper's ``iou`` / ``miou`` in every step's info (costs a metric pass per step).
    """

    env_id: str = "GPOcc/Explore-v0"
    image_size: int = 64
    observation_keys: tuple[str, ...] = ("rgb", "depth", "pose", "map", "coverage")
    mapper: MapperChoice = "oracle"
    mapper_checkpoint: str | None = None
    mapper_image_size: int | None = 128
    mapper_keyframe_every: int = 0
    reward: RewardPreset = "coverage"
    coverage_weight: float = 1.0
    occupancy_weight: float = 20.0
    embodied_weight: float = 100.0
    collision_penalty: float = 0.0
    max_episode_steps: int = 500
    info_metrics: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "observation_keys", tuple(self.observation_keys))
        if self.reward not in REWARD_PRESETS:
            raise ValueError(f"EnvSpec.reward must be one of {list(REWARD_PRESETS)}, got {self.reward!r}")
        if self.mapper not in mapper_names():
            raise ValueError(f"EnvSpec.mapper must be one of {list(mapper_names())}, got {self.mapper!r}")
        if self.mapper == "gpocc" and not self.mapper_checkpoint:
            raise ValueError(
                f"EnvSpec: mapper='gpocc' needs mapper_checkpoint (e.g. {DEFAULT_GPOCC_CHECKPOINT!r})"
            )
        if not (is_int(self.mapper_keyframe_every) and self.mapper_keyframe_every >= 0):
            raise ValueError(
                f"EnvSpec.mapper_keyframe_every must be an int >= 0, got {self.mapper_keyframe_every!r}"
            )
        if self.mapper_keyframe_every and self.mapper != "gpocc":
            raise ValueError("EnvSpec.mapper_keyframe_every applies to mapper='gpocc' only; leave it 0")
        if not (is_int(self.image_size) and self.image_size >= 16):
            raise ValueError(f"EnvSpec.image_size must be an int >= 16, got {self.image_size!r}")
        if not (is_int(self.max_episode_steps) and self.max_episode_steps > 0):
            raise ValueError(
                f"EnvSpec.max_episode_steps must be a positive int, got {self.max_episode_steps!r}"
            )
        for name in ("coverage_weight", "occupancy_weight", "embodied_weight", "collision_penalty"):
            v = getattr(self, name)
            if not (is_number(v) and math.isfinite(v) and v >= 0):
                raise ValueError(f"EnvSpec.{name} must be a finite number >= 0, got {v!r}")

    def make_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``gymnasium.make(self.env_id, **kwargs)``."""
        reward = {
            "coverage": self.coverage_weight if self.reward != "occupancy" else 0.0,
            "occupancy": self.occupancy_weight if self.reward in ("occupancy", "both", "all") else 0.0,
            "embodied": self.embodied_weight if self.reward in ("embodied", "all") else 0.0,
            "collision": self.collision_penalty,
        }
        kwargs: dict[str, Any] = {
            "camera": {"width": self.image_size, "height": self.image_size},
            "observation": {"keys": tuple(self.observation_keys)},
            "reward": reward,
            "mapper": self.mapper,
            "info_metrics": self.info_metrics,
            "max_episode_steps": self.max_episode_steps,
        }
        if self.mapper == "gpocc":
            kwargs["mapper_kwargs"] = {"checkpoint": self.mapper_checkpoint}
            if self.mapper_image_size is not None and self.mapper_image_size != self.image_size:
                size = int(self.mapper_image_size)
                kwargs["mapper_kwargs"]["image_size"] = (size, size)
            if self.mapper_keyframe_every:
                kwargs["mapper_kwargs"]["keyframe_every"] = self.mapper_keyframe_every
        if self.env_id == "GPOcc/ExploreMultiView-v0":
            kwargs["camera"]["num_cameras"] = 4  # make() replaces the variant's camera dict as a whole
        return kwargs


@dataclass(frozen=True)
class ScenePoolSpec(StrictConfig):
    """A fixed pool of procedural scenes: indices ``first .. first + count - 1`` of ``split``."""

    split: Split = "train"
    count: int = 4
    first: int = 0

    def __post_init__(self) -> None:
        if self.split not in ("train", "val", "test"):
            raise ValueError(f"ScenePoolSpec.split must be 'train', 'val' or 'test', got {self.split!r}")
        if not (is_int(self.count) and self.count > 0) or not is_int(self.first) or self.first < 0:
            raise ValueError(f"ScenePoolSpec: need count > 0 and first >= 0, got {self.count}, {self.first}")

    @property
    def indices(self) -> list[int]:
        return list(range(self.first, self.first + self.count))


_SCENES = SceneCache(size=16)  # the pools' scenes, kept for the whole process


def split_scene(split: str, index: int) -> Any:
    """Procedural scene ``index`` of ``split``, generated once per process (the project's scene cache,
    :class:`gpocc_env.scenes.cache.SceneCache`, keeping the last 16 alive).

    Returning the same object keeps the env's per-scene caches (keyed by the scene object) warm
    across envs of one process, e.g. the episodes of an evaluation and the tests.
    """
    return _SCENES.get(f"{split}:{int(index)}")


class ScenePool(gym.Wrapper):
    """Draws each episode's scene from a fixed list of split indices (unless the caller passes one).

    The scenes are generated once per process and passed to the env as objects, so the env's caches
    (ground truth, renderer) are reused. The draw uses the reset seed, so a seeded reset picks the
    same scene and, through the env, the same start pose.

    Args:
        env: An ``ExploreEnv`` (possibly wrapped).
        split: Split of the indices.
        indices: Split indices of the pool.
    """

    def __init__(self, env: gym.Env, split: Split, indices: Sequence[int]) -> None:
        super().__init__(env)
        if not indices:
            raise ValueError("ScenePool: indices must not be empty")
        self.split = split
        self.indices = [int(i) for i in indices]
        self._rng = np.random.default_rng()

    def scene(self, index: int) -> Any:
        """The scene of split index ``index`` (one object per process, see :func:`split_scene`)."""
        return split_scene(self.split, index)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        options = dict(options or {})
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        if "scene" not in options:
            options["scene"] = self.scene(self.indices[int(self._rng.integers(len(self.indices)))])
        return self.env.reset(seed=seed, options=options)


def _is_hwc_image(space: gym.spaces.Space) -> bool:
    """A uint8 ``[H, W, C]`` box whose channel axis is last (``rgb`` of either layout, ``map`` in ``"hwc"``)."""
    shape = getattr(space, "shape", None) or ()
    return (
        getattr(space, "dtype", None) == np.uint8 and len(shape) == 3 and shape[-1] < min(shape[0], shape[1])
    )


class ChannelsFirstImages(gym.ObservationWrapper):
    """uint8 images (``rgb`` / ``rgb_i``, ``map``) from ``[H, W, C]`` to ``[C, H, W]``; float ``depth`` is left as is.

    SB3's automatic ``VecTransposeImage`` refuses a ``Dict`` mixing channel-first and channel-last
    images, so SB3 envs get every uint8 image channel-first up front, whatever the env's
    ``observation.image_layout`` (keys already channel-first are untouched).
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        spaces = dict(env.observation_space.spaces)  # type: ignore[attr-defined]
        self.keys = [k for k, sp in spaces.items() if _is_hwc_image(sp)]
        for k in self.keys:
            h, w, c = spaces[k].shape
            spaces[k] = gym.spaces.Box(0, 255, (c, h, w), np.uint8)
        self.observation_space = gym.spaces.Dict(spaces)

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out = dict(observation)
        for k in self.keys:
            out[k] = np.ascontiguousarray(np.transpose(observation[k], (2, 0, 1)))  # [H, W, C] -> [C, H, W]
        return out


def make_env(
    spec: EnvSpec,
    pool: ScenePoolSpec | None = None,
    render_mode: str | None = None,
    indices: Sequence[int] | None = None,
) -> gym.Env:
    """One env of ``spec``; with ``pool`` (or explicit ``indices`` of ``pool.split``) wrapped in a :class:`ScenePool`."""
    env = gym.make(spec.env_id, render_mode=render_mode, **spec.make_kwargs())
    if pool is not None:
        env = ScenePool(env, pool.split, pool.indices if indices is None else indices)
    return env


def worker_indices(pool: ScenePoolSpec, rank: int, n_workers: int) -> list[int]:
    """The pool's indices a vector-env worker draws from: a disjoint share when the pool is big enough.

    Each worker keeps a few scenes cached; sharing the pool out keeps every worker's share small.
    """
    share = pool.indices[rank::n_workers]
    return share or pool.indices


def worker_env_builder(
    spec: EnvSpec, pool: ScenePoolSpec, rank: int, n_envs: int, monitor_dir: str | None, one_thread: bool
) -> Callable[[], gym.Env]:
    """The function a vector env calls (in its worker) to build worker ``rank``'s monitored env;
    with ``one_thread`` it first sets torch to one thread (:func:`make_vec_env`)."""

    def build() -> gym.Env:
        from stable_baselines3.common.monitor import Monitor

        if one_thread:
            import torch

            torch.set_num_threads(1)
        env = ChannelsFirstImages(make_env(spec, pool, indices=worker_indices(pool, rank, n_envs)))
        return Monitor(env, None if monitor_dir is None else f"{monitor_dir}/worker_{rank}")

    return build


def make_vec_env(
    spec: EnvSpec,
    pool: ScenePoolSpec,
    n_envs: int,
    seed: int,
    vec_env: VecEnvKind = "subproc",
    monitor_dir: str | None = None,
) -> Any:
    """An SB3 ``VecEnv`` of ``n_envs`` copies (``SubprocVecEnv`` unless ``n_envs == 1`` or ``vec_env="dummy"``;
    ``vec_env="free_running"``: a :class:`~agents.sb3.free_running.FreeRunningVecEnv`, one worker
    process per env whatever ``n_envs``, so that the learner stays apart from the env).

    Each worker process runs torch, OpenBLAS, OpenMP and MKL on one thread
    (:func:`one_thread_children`): the workers share the machine's cores with each other and the
    learner, and threads spin-wait when their cores are taken (the learned mapper's step measured
    several times slower with 2 torch threads per worker on 2 cores; NumPy's OpenBLAS threads made
    a lone 64 px learned-mapper env step 1.24 cores at 29 steps/s against 1.00 core at 33).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if vec_env not in VEC_ENV_KINDS:
        raise ValueError(f"make_vec_env: vec_env must be one of {list(VEC_ENV_KINDS)}, got {vec_env!r}")
    in_workers = vec_env == "free_running" or (vec_env == "subproc" and n_envs > 1)
    fns = [
        worker_env_builder(spec, pool, r, n_envs, monitor_dir, one_thread=in_workers) for r in range(n_envs)
    ]
    if not in_workers:
        venv = DummyVecEnv(fns)
    else:
        from agents.sb3.free_running import FreeRunningVecEnv

        with one_thread_children():  # the workers start (and load NumPy) inside the constructor
            venv = FreeRunningVecEnv(fns) if vec_env == "free_running" else SubprocVecEnv(fns)
    venv.seed(seed)
    return venv
