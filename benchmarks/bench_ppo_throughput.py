"""PPO training throughput on ``GPOcc/Explore-v0``: env steps per second with 1 and 2 workers.

Each run trains PPO (the defaults of ``agents.sb3.config``, 64 px images, the oracle mapper or, with
``--mapper gpocc``, the shipped default GPOcc++ checkpoint with the env's settings and the reward
``both``: coverage + the learned mapper's scene-IoU gain, as a policy trained with it in the loop) for
``--rollouts`` rollouts of ``--n-steps`` steps per worker. The first rollout is warm-up (scene
generation, voxelisation, renderer start-up); the figure is env steps per second over the others,
PPO updates included (what a training run sees), and the share of it spent collecting rollouts (the
rest is the PPO update). ``--vec-env subproc`` (default): 1 worker uses ``DummyVecEnv``, more
``SubprocVecEnv`` (lockstep: the learner samples every step's actions); ``--vec-env free_running``:
one process per worker, each with a copy of the policy, collecting its rollout on its own
(``agents/sb3/free_running.py``), then the same PPO update.
``--vector-env-steps N`` first times the vector env alone (random actions, no learner): a synchronous
vector step lasts as long as its slowest worker's env step, so with the learned mapper, whose
keyframe steps cost tens of times its other steps, the median and p90 show how often a worker waits.

Usage:
    PYOPENGL_PLATFORM=egl .venv/bin/python benchmarks/bench_ppo_throughput.py [--workers 1 2] [--n-steps 128] [--rollouts 3]
        [--mapper oracle|gpocc] [--n-epochs N] [--batch-size N] [--update-threads N] [--vector-env-steps N]
        [--keyframe-every K] [--vec-env subproc|free_running] [--repeats N]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the training CLI: agents/sb3/train_cli.py

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agents.env_factory import EnvSpec, ScenePoolSpec, make_vec_env
from agents.sb3.config import PolicyTrainConfig
from agents.sb3.train import train_policy
from perception.default_checkpoint import DEFAULT_CHECKPOINT


class RolloutClock(BaseCallback):
    """Wall time and step counter at the start of every rollout, and at the end of training.

    ``rollout_s`` holds each rollout's collection time (its start to its end); the rest of a rollout's
    period is the update that follows it.
    """

    def __init__(self) -> None:
        super().__init__()
        self.marks: list[tuple[float, int]] = []
        self.rollout_s: list[float] = []

    def _on_rollout_start(self) -> None:
        self.marks.append((time.perf_counter(), self.num_timesteps))

    def _on_rollout_end(self) -> None:
        self.rollout_s.append(time.perf_counter() - self.marks[-1][0])

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self.marks.append((time.perf_counter(), self.num_timesteps))


def bench_env(mapper: str, keyframe_every: int = 0) -> EnvSpec:
    """The training env of this benchmark: 64 px, 250-step episodes, the reward a run with ``mapper`` uses."""
    learned = mapper == "gpocc"
    return EnvSpec(
        mapper_keyframe_every=keyframe_every,
        image_size=64,
        max_episode_steps=250,
        mapper=mapper,
        mapper_checkpoint=str(DEFAULT_CHECKPOINT) if learned else None,
        reward="both" if learned else "coverage",
    )


def measure_vector_env(
    workers: int, steps: int, mapper: str, keyframe_every: int = 0
) -> tuple[float, np.ndarray]:
    """``(env steps/s, [steps] seconds per vector step)`` of the vector env alone, random actions.

    No learner: what the workers deliver when nobody waits on a policy. The first 50 vector steps
    (scene start-up) are not timed.
    """
    venv = make_vec_env(
        bench_env(mapper, keyframe_every), ScenePoolSpec(split="train", count=2 * workers), workers, seed=0
    )
    rng = np.random.default_rng(0)
    try:
        venv.reset()
        for _ in range(50):
            venv.step(rng.integers(3, size=workers))
        times = np.empty(steps)
        for i in range(steps):
            t0 = time.perf_counter()
            venv.step(rng.integers(3, size=workers))
            times[i] = time.perf_counter() - t0
    finally:
        venv.close()
    return workers * steps / times.sum(), times


def measure(
    workers: int,
    n_steps: int,
    rollouts: int,
    mapper: str = "oracle",
    algo_kwargs: dict[str, int] | None = None,
    update_threads: int | None = None,
    keyframe_every: int = 0,
    vec_env: str = "subproc",
) -> tuple[float, float, float]:
    """``(steady env steps/s, whole-run env steps/s, share of the steady time spent collecting)``."""
    clock = RolloutClock()
    env = bench_env(mapper, keyframe_every)
    with tempfile.TemporaryDirectory() as out:
        config = PolicyTrainConfig(
            total_timesteps=n_steps * workers * rollouts,
            env=env,
            train_scenes=ScenePoolSpec(split="train", count=2 * workers),
            n_envs=workers,
            vec_env=vec_env,
            eval_freq=0,
            checkpoint_freq=0,
            tensorboard=False,
            output_dir=out,
            algo_kwargs={"n_steps": n_steps, "batch_size": 64, **(algo_kwargs or {})},
            update_threads=update_threads,
        )
        result = train_policy(config, callbacks=[clock])
    (t1, s1), (t_end, s_end) = clock.marks[1], clock.marks[-1]
    collecting = sum(clock.rollout_s[1:]) / (t_end - t1)
    return (s_end - s1) / (t_end - t1), result.steps_per_s, collecting


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--n-steps", type=int, default=128, help="rollout steps per worker")
    p.add_argument("--rollouts", type=int, default=3, help="rollouts per run (the first is warm-up)")
    p.add_argument("--mapper", choices=["oracle", "gpocc"], default="oracle")
    p.add_argument("--n-epochs", type=int, help="PPO epochs per update (default: agents.sb3.config's)")
    p.add_argument("--batch-size", type=int, help="PPO minibatch (default: 64)")
    p.add_argument("--update-threads", type=int, help="learner torch threads during the update (default: 1)")
    p.add_argument(
        "--keyframe-every",
        type=int,
        default=0,
        help="learned mapper: integrate every k-th step (EnvSpec.mapper_keyframe_every); 0: the env's motion rule",
    )
    p.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="run the worker counts this many times in turn and print the medians (the VM's speed drifts)",
    )
    p.add_argument(
        "--vec-env",
        choices=["subproc", "free_running"],
        default="subproc",
        help="PPO's collection: lockstep SubprocVecEnv, or free-running workers with a policy copy each",
    )
    p.add_argument(
        "--vector-env-steps",
        type=int,
        default=0,
        help="first time the vector env alone (no learner, random actions) for this many vector steps",
    )
    args = p.parse_args()
    algo_kwargs = {k: v for k, v in (("n_epochs", args.n_epochs), ("batch_size", args.batch_size)) if v}
    if args.rollouts < 2:
        p.error("--rollouts must be at least 2 (the first is warm-up)")
    print(
        f"PPO on GPOcc/Explore-v0, 64 px, {args.mapper} mapper, n_steps={args.n_steps} per worker, "
        f"{algo_kwargs or 'default epochs / minibatch'}, update threads {args.update_threads or 1}, "
        f"keyframes {f'every {args.keyframe_every} steps' if args.keyframe_every else 'by motion'}, "
        f"collection {args.vec_env}, "
        f"cpu threads={os.cpu_count()}"
    )
    if args.vector_env_steps:
        print("vector env alone, random actions (a vector step waits for its slowest worker):")
        print("| workers | env steps/s | vector step median ms | p90 ms | mean ms |")
        print("| --- | --- | --- | --- | --- |")
        for w in args.workers:
            rate, t = measure_vector_env(w, args.vector_env_steps, args.mapper, args.keyframe_every)
            ms = 1000 * t
            print(
                f"| {w} | {rate:.1f} | {np.median(ms):.1f} | {np.percentile(ms, 90):.1f} | {ms.mean():.1f} |",
                flush=True,
            )
        print("PPO:")
    print("| workers | env steps/s (steady) | env steps/s (whole run, start-up included) | time collecting |")
    print("| --- | --- | --- | --- |")
    steady_by_workers: dict[int, list[float]] = {w: [] for w in args.workers}
    for rep in range(args.repeats):
        base = None
        for w in args.workers:
            steady, whole, collecting = measure(
                w,
                args.n_steps,
                args.rollouts,
                args.mapper,
                algo_kwargs,
                args.update_threads,
                args.keyframe_every,
                args.vec_env,
            )
            base = base or steady
            steady_by_workers[w].append(steady)
            label = f"{w}" if args.repeats == 1 else f"{w} (repeat {rep + 1})"
            print(
                f"| {label} | {steady:.1f} ({steady / base:.2f}x) | {whole:.1f} | {collecting:.0%} |",
                flush=True,
            )
    if args.repeats > 1:  # the machine's speed drifts between runs: the medians over the repeats
        first = args.workers[0]
        medians = {w: float(np.median(v)) for w, v in steady_by_workers.items()}
        print(
            "median over the repeats: "
            + ", ".join(
                f"{w} workers {m:.1f} env steps/s ({m / medians[first]:.2f}x)" for w, m in medians.items()
            )
        )


if __name__ == "__main__":
    main()
