"""PPO training throughput on ``GPOcc/Explore-v0``: env steps per second with 1 and 2 workers.

Each run trains PPO (the defaults of ``agents.sb3.config``, 64 px images, the oracle mapper or, with
``--mapper gpocc``, the shipped default GPOcc++ checkpoint with the env's settings and the reward
``both``: coverage + the learned mapper's scene-IoU gain, as a policy trained with it in the loop) for
``--rollouts`` rollouts of ``--n-steps`` steps per worker. The first rollout is warm-up (scene
generation, voxelisation, renderer start-up); the figure is env steps per second over the others,
PPO updates included (what a training run sees). 1 worker uses ``DummyVecEnv``, more ``SubprocVecEnv``.

Usage:
    PYOPENGL_PLATFORM=egl .venv/bin/python benchmarks/bench_ppo_throughput.py [--workers 1 2] [--n-steps 128] [--rollouts 3]
        [--mapper oracle|gpocc]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from stable_baselines3.common.callbacks import BaseCallback

from agents.env_factory import EnvSpec, ScenePoolSpec
from agents.sb3.config import PolicyTrainConfig
from agents.sb3.train import train_policy
from perception.default_checkpoint import DEFAULT_CHECKPOINT


class RolloutClock(BaseCallback):
    """Wall time and step counter at the start of every rollout, and at the end of training."""

    def __init__(self) -> None:
        super().__init__()
        self.marks: list[tuple[float, int]] = []

    def _on_rollout_start(self) -> None:
        self.marks.append((time.perf_counter(), self.num_timesteps))

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self.marks.append((time.perf_counter(), self.num_timesteps))


def measure(workers: int, n_steps: int, rollouts: int, mapper: str = "oracle") -> tuple[float, float]:
    """``(steady env steps/s, whole-run env steps/s)`` of one PPO run."""
    clock = RolloutClock()
    learned = mapper == "gpocc"
    env = EnvSpec(
        image_size=64,
        max_episode_steps=250,
        mapper=mapper,
        mapper_checkpoint=str(DEFAULT_CHECKPOINT) if learned else None,
        reward="both" if learned else "coverage",
    )
    with tempfile.TemporaryDirectory() as out:
        config = PolicyTrainConfig(
            total_timesteps=n_steps * workers * rollouts,
            env=env,
            train_scenes=ScenePoolSpec(split="train", count=2 * workers),
            n_envs=workers,
            eval_freq=0,
            checkpoint_freq=0,
            tensorboard=False,
            output_dir=out,
            algo_kwargs={"n_steps": n_steps, "batch_size": 64},
        )
        result = train_policy(config, callbacks=[clock])
    (t1, s1), (t_end, s_end) = clock.marks[1], clock.marks[-1]
    return (s_end - s1) / (t_end - t1), result.steps_per_s


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--n-steps", type=int, default=128, help="rollout steps per worker")
    p.add_argument("--rollouts", type=int, default=3, help="rollouts per run (the first is warm-up)")
    p.add_argument("--mapper", choices=["oracle", "gpocc"], default="oracle")
    args = p.parse_args()
    if args.rollouts < 2:
        p.error("--rollouts must be at least 2 (the first is warm-up)")
    print(
        f"PPO on GPOcc/Explore-v0, 64 px, {args.mapper} mapper, n_steps={args.n_steps} per worker, cpu threads={os.cpu_count()}"
    )
    print("| workers | env steps/s (steady) | env steps/s (whole run, start-up included) |")
    print("| --- | --- | --- |")
    for w in args.workers:
        steady, whole = measure(w, args.n_steps, args.rollouts, args.mapper)
        print(f"| {w} | {steady:.1f} | {whole:.1f} |", flush=True)


if __name__ == "__main__":
    main()
