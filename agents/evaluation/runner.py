"""Scripted-walk occupancy evaluation: N episodes per agent, coverage over steps, collisions, IoU / mIoU.

Episode ``i`` runs on pool scene ``i % scenes`` with env seed ``seed + i`` for *every* agent, so all
agents start from the same pose in the same scene. Per step it records the explored floor area
(m^2) and ratio; every ``metric_every`` steps and at the end the mapper's scene-level IoU / mIoU on
the voxels observed so far (the embodied protocol of docs/architecture.md, ``ExploreEnv.metrics``).
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.env_factory import (
    DEFAULT_GPOCC_CHECKPOINT,
    EnvSpec,
    MapperChoice,
    ScenePool,
    ScenePoolSpec,
    Split,
    make_env,
)
from agents.scripted.base import ScriptedAgent
from gpocc_env.core.config import StrictConfig, is_int
from gpocc_env.core.files import atomic_write_text, sha256_of
from gpocc_env.core.threads import torch_threads
from gpocc_env.mappers.registry import mapper_names

logger = logging.getLogger(__name__)

AgentFactory = Callable[[int], ScriptedAgent]  # seed -> agent


@dataclass(frozen=True)
class PolicyEvalConfig(StrictConfig):
    """Attributes:
    split: Split of the evaluation scenes (``val`` = held out from training).
    scenes: Scenes of the pool (split indices ``first_scene .. first_scene + scenes - 1``).
    first_scene: First split index of the pool.
    episodes: Episodes per agent.
    steps: Steps per episode (Habitat exploration: 500).
    mapper: A name of ``gpocc_env.mappers.mapper_names()`` (``"oracle"``, ``"gpocc"``).
    mapper_checkpoint: GPOcc++ checkpoint (``mapper="gpocc"``); default ``perception.default_checkpoint.DEFAULT_CHECKPOINT``.
    seed: Seed of episode 0 (episode i uses ``seed + i``).
    image_size: Rendered image side, pixels (a PPO policy needs its training size).
    metric_every: Steps between IoU / mIoU samples (0: only at the end).
    deterministic_policies: Saved SB3 policies take their most likely action (else they sample).
    trust_pickle: Allow saved policies given as SB3 ``.zip`` files, whose pickled data runs code
        when loaded (weights-only ``policy.pt`` files need no trust).
    video_episodes: Record a video of this many first episodes per agent.
    output_dir: Where :func:`write_outputs` puts the table, plot, JSON and videos.
    torch_threads: ``torch.set_num_threads`` during the run (restored afterwards); None: torch's
        default. Give 1 when other processes share the cores: torch's threads spin-wait on a taken
        core (an evaluation with the learned mapper beside a 2-worker training run took 267 s for an
        episode on torch's 2 threads and 37 s on 1).
    """

    split: Split = "val"
    scenes: int = 3
    first_scene: int = 0
    episodes: int = 3
    steps: int = 500
    mapper: MapperChoice = "oracle"
    mapper_checkpoint: str | None = None
    seed: int = 0
    image_size: int = 64
    metric_every: int = 50
    deterministic_policies: bool = False
    trust_pickle: bool = False
    video_episodes: int = 0
    output_dir: str | None = None
    torch_threads: int | None = None

    def __post_init__(self) -> None:
        for name in ("scenes", "episodes", "steps"):
            v = getattr(self, name)
            if not (is_int(v) and v > 0):
                raise ValueError(f"PolicyEvalConfig.{name} must be a positive int, got {v!r}")
        for name in ("metric_every", "video_episodes", "first_scene"):
            v = getattr(self, name)
            if not (is_int(v) and v >= 0):
                raise ValueError(f"PolicyEvalConfig.{name} must be an int >= 0, got {v!r}")
        if self.torch_threads is not None and not (is_int(self.torch_threads) and self.torch_threads > 0):
            raise ValueError(
                f"PolicyEvalConfig.torch_threads must be a positive int or None, got {self.torch_threads!r}"
            )
        if self.mapper not in mapper_names():
            raise ValueError(
                f"PolicyEvalConfig.mapper must be one of {list(mapper_names())}, got {self.mapper!r}"
            )
        if self.mapper == "gpocc" and self.mapper_checkpoint is None:
            object.__setattr__(self, "mapper_checkpoint", DEFAULT_GPOCC_CHECKPOINT)
        if self.mapper == "gpocc" and not Path(self.mapper_checkpoint).is_file():  # type: ignore[arg-type]
            raise FileNotFoundError(
                f"PolicyEvalConfig: mapper='gpocc' needs a GPOcc++ checkpoint; none at {self.mapper_checkpoint!r}"
            )

    def env_spec(self) -> EnvSpec:
        return EnvSpec(
            image_size=self.image_size,
            mapper=self.mapper,
            mapper_checkpoint=self.mapper_checkpoint,
            max_episode_steps=self.steps,
        )


@dataclass
class EpisodeRecord:
    """One agent's episode. Curves have one entry per step, the reset included (``steps + 1``)."""

    agent: str
    episode: int
    scene: str
    seed: int
    area_m2: list[float] = field(default_factory=list)
    ratio: list[float] = field(default_factory=list)
    collisions: int = 0
    metric_steps: list[int] = field(default_factory=list)
    iou: list[float] = field(default_factory=list)
    miou: list[float] = field(default_factory=list)
    scene_iou: list[float] = field(default_factory=list)  # binary IoU on the whole scene grid
    seconds: float = 0.0
    video: str | None = None

    @property
    def final_iou(self) -> float:
        return self.iou[-1] if self.iou else float("nan")

    @property
    def final_miou(self) -> float:
        return self.miou[-1] if self.miou else float("nan")

    @property
    def final_scene_iou(self) -> float:
        return self.scene_iou[-1] if self.scene_iou else float("nan")


@dataclass
class EvalResults:
    """All episodes of an evaluation, in the order they ran.

    ``mapper_sha256`` names the learned mapper's checkpoint by its bytes (None for the oracle, and in
    results written before it was recorded): a path such as the shipped default's names a file that
    a later commit may replace, so :func:`merge_results` compares these instead of the paths.
    """

    config: PolicyEvalConfig
    agents: list[str]
    records: list[EpisodeRecord]
    mapper_sha256: str | None = None

    def by_agent(self, agent: str) -> list[EpisodeRecord]:
        return [r for r in self.records if r.agent == agent]

    def curve(self, agent: str, key: str) -> np.ndarray:
        """``[episodes, steps + 1]`` of ``area_m2`` or ``ratio`` (episodes ending early are padded with their last value)."""
        rows = [getattr(r, key) for r in self.by_agent(agent)]
        n = max(len(v) for v in rows)
        return np.array([v + [v[-1]] * (n - len(v)) for v in rows], dtype=np.float64)

    def to_json(self) -> dict[str, Any]:
        out = {
            "config": self.config.to_dict(),
            "agents": self.agents,
            "records": [asdict(r) for r in self.records],
        }
        if self.mapper_sha256 is not None:
            out["mapper_sha256"] = self.mapper_sha256
        return out

    def save_json(self, path: str | Path) -> None:
        atomic_write_text(path, json.dumps(self.to_json()))

    @classmethod
    def load_json(cls, path: str | Path) -> EvalResults:
        """The results :meth:`save_json` wrote (``results.json`` of an evaluation's output folder)."""
        data = json.loads(Path(path).read_text())
        try:
            config = PolicyEvalConfig.from_dict(data["config"])
            records = [EpisodeRecord(**r) for r in data["records"]]
            return cls(config, list(data["agents"]), records, data.get("mapper_sha256"))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: not the results.json of an evaluation ({exc})") from exc


def merge_results(parts: Sequence[EvalResults]) -> EvalResults:
    """One :class:`EvalResults` of evaluations that ran the same episodes for different agents
    (e.g. in parallel processes): their configs must agree except for ``output_dir``.

    The mapper's checkpoint is compared by its bytes where every part recorded them
    (``mapper_sha256``): the same file under two paths merges, two files under one path do not.
    Parts without the digest (older results) must name the same path.
    """
    if not parts:
        raise ValueError("merge_results: nothing to merge")
    digests = {p.mapper_sha256 for p in parts}
    by_bytes = None not in digests
    if by_bytes and len(digests) > 1:
        paths = [p.config.mapper_checkpoint for p in parts]
        raise ValueError(
            f"merge_results: the evaluations ran different mapper checkpoints (sha256 "
            f"{sorted(d[:12] for d in digests)}, paths {paths}); evaluate them with the same file"
        )
    ignored = {"output_dir": None, **({"mapper_checkpoint": None} if by_bytes else {})}
    same = lambda r: {**r.config.to_dict(), **ignored}  # noqa: E731
    agents: list[str] = []
    for i, part in enumerate(parts):
        if same(part) != same(parts[0]):
            diff = sorted(k for k, v in same(part).items() if same(parts[0])[k] != v)
            raise ValueError(f"merge_results: evaluation {i} differs from the first in {diff}")
        taken = set(agents) & set(part.agents)
        if taken:
            raise ValueError(f"merge_results: agents {sorted(taken)} appear in two evaluations")
        agents += part.agents
    records = [r for part in parts for r in part.records]
    return EvalResults(parts[0].config, agents, records, parts[0].mapper_sha256 if by_bytes else None)


def _run_episode(
    env: Any,
    pool: ScenePool,
    agent: ScriptedAgent,
    name: str,
    episode: int,
    scene_index: int,
    seed: int,
    cfg: PolicyEvalConfig,
    video_path: Path | None,
) -> EpisodeRecord:
    t0 = time.perf_counter()
    agent.reset(seed=seed)
    options = dict(agent.reset_options() or {})
    options.setdefault("scene", pool.scene(scene_index))
    obs, info = env.reset(seed=seed, options=options)
    rec = EpisodeRecord(name, episode, str(info["scene"]), seed)
    frames = [env.render()] if video_path is not None else None

    def sample(step: int) -> None:
        m = env.unwrapped.metrics()
        rec.metric_steps.append(step)
        rec.iou.append(float(m["iou"]))
        rec.miou.append(float(m["miou"]))
        rec.scene_iou.append(float(m["scene_iou"]))

    rec.area_m2.append(float(info["explored_area_m2"]))
    rec.ratio.append(float(info["explored_ratio"]))
    for step in range(1, cfg.steps + 1):
        obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
        rec.area_m2.append(float(info["explored_area_m2"]))
        rec.ratio.append(float(info["explored_ratio"]))
        if frames is not None:
            frames.append(env.render())
        done = terminated or truncated or step == cfg.steps
        if (cfg.metric_every and step % cfg.metric_every == 0) or done:
            sample(step)
        if done:
            break
    rec.collisions = int(info["collisions"])
    if frames is not None and video_path is not None:
        from agents.evaluation.video import write_video

        rec.video = str(write_video(frames, video_path))
    rec.seconds = time.perf_counter() - t0
    return rec


def run_scripted_eval(
    agents: Mapping[str, AgentFactory] | Sequence[str],
    config: PolicyEvalConfig | None = None,
) -> EvalResults:
    """Run every agent for ``config.episodes`` episodes (see the module docstring).

    Args:
        agents: Scripted agent names (``random``, ``forward_turn``, ``frontier``, ``ppo:<policy.pt>``) or a
            mapping ``label -> factory(seed) -> agent`` (any object with ``reset`` / ``act``).
        config: Split, scenes, episodes, steps, mapper, seed, videos.
    """
    cfg = config or PolicyEvalConfig()
    with torch_threads(cfg.torch_threads):  # the caller's process gets its count back
        return _run_all(agents, cfg)


def _run_all(agents: Mapping[str, AgentFactory] | Sequence[str], cfg: PolicyEvalConfig) -> EvalResults:
    from tqdm.auto import tqdm

    factories = resolve_agents(agents, cfg.deterministic_policies, cfg.trust_pickle)
    digest = _mapper_sha256(cfg)  # before the episodes: the file they read
    pool_spec = ScenePoolSpec(split=cfg.split, count=cfg.scenes, first=cfg.first_scene)
    env = make_env(cfg.env_spec(), pool_spec, render_mode="rgb_array" if cfg.video_episodes else None)
    pool = env  # the outermost wrapper: it hands out the pool's scene objects
    assert isinstance(pool, ScenePool)
    video_dir = Path(cfg.output_dir or "outputs/eval") / "videos"
    records = []
    built = {name: factory(cfg.seed) for name, factory in factories.items()}
    try:
        with tqdm(total=cfg.episodes * len(built), desc="eval episodes", leave=False) as bar:
            # Episode-major order: consecutive agents reuse the scene the env already set up.
            for ep in range(cfg.episodes):
                scene_index, seed = pool_spec.indices[ep % cfg.scenes], cfg.seed + ep
                for name, agent in built.items():
                    video = video_dir / f"{name}_ep{ep}.gif" if ep < cfg.video_episodes else None
                    rec = _run_episode(env, pool, agent, name, ep, scene_index, seed, cfg, video)
                    logger.info(
                        "%s episode %d (%s): %.2f m^2, ratio %.3f, %d collisions, IoU %.3f, %.0f s",
                        name, ep, rec.scene, rec.area_m2[-1], rec.ratio[-1], rec.collisions, rec.final_iou, rec.seconds,
                    )  # fmt: skip
                    records.append(rec)
                    bar.update()
    finally:
        env.close()
    return EvalResults(cfg, list(built), records, digest)


def _mapper_sha256(cfg: PolicyEvalConfig) -> str | None:
    """The digest of the checkpoint the evaluation's learned mapper read (None for other mappers)."""
    if cfg.mapper != "gpocc":
        return None
    return sha256_of(cfg.mapper_checkpoint)  # type: ignore[arg-type]  # __post_init__ set the default


def resolve_agents(
    agents: Mapping[str, AgentFactory] | Sequence[str],
    deterministic_policies: bool = False,
    trust_pickle: bool = False,
) -> dict[str, AgentFactory]:
    """Names -> factories: scripted names via the registry, ``ppo:<path>`` (or ``<label>=<path>``) as saved policies.

    A policy path is a weights-only ``policy.pt``, or an SB3 ``.zip`` with ``trust_pickle``; an
    untrusted zip is refused here, before any episode runs.
    """
    if isinstance(agents, Mapping):
        return dict(agents)
    from agents.scripted.registry import make_agent

    out: dict[str, AgentFactory] = {}
    for spec in agents:
        label, path = _policy_spec(spec)
        if path is not None:
            from agents.sb3.policy_agent import PolicyAgent

            if Path(path).suffix.lower() == ".zip" and not trust_pickle:
                from agents.sb3.policy_io import untrusted_zip_error

                raise untrusted_zip_error(Path(path))
            det, trust = deterministic_policies, trust_pickle
            out[label] = lambda seed, p=path, n=label, d=det, t=trust: PolicyAgent.load(
                p, deterministic=d, name=n, trust_pickle=t
            )
        else:
            make_agent(spec)  # fail early on an unknown name
            out[spec] = lambda seed, n=spec: make_agent(n, seed=seed)
    if not out:
        raise ValueError("run_scripted_eval: no agents given")
    return out


def _policy_spec(spec: str) -> tuple[str, str | None]:
    """``"ppo:runs/x/policy.pt"`` -> ``("ppo", path)``; ``"mine=runs/x/policy.pt"`` -> ``("mine", path)``."""
    saved = spec.endswith((".pt", ".zip"))
    if "=" in spec and saved:
        label, path = spec.split("=", 1)
        return label, path
    if ":" in spec:
        algo, path = spec.split(":", 1)
        return algo, path
    if saved:
        return Path(spec).stem, spec
    return spec, None
