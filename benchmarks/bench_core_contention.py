"""How much two processes slow each other down on this machine: the ceiling of any 2-worker speedup.

Runs one workload in 1 process, then the same workload in N processes at once (each on one torch /
BLAS thread, as a ``SubprocVecEnv`` worker of the training CLI runs), and prints the seconds per
iteration of each and the speedup N processes give over one (``N * solo / concurrent``). A rollout
with N workers cannot beat that speedup on the workload its workers spend their time in, whatever
the vector env does, so it bounds the PPO throughput figure of ``bench_ppo_throughput.py``.

Workloads:
- ``alu``: a 48 x 48 float32 matrix product repeated (fits in L1 / L2: arithmetic only).
- ``stream``: a sum over 64 MB of float32 (memory bandwidth).
- ``keyframe``: one GPOcc++ forward of the env's default learned mapper checkpoint on a 64 x 64
  RGB-D frame (``stream_step``), the model alone.
- ``env_step``: one step of ``GPOcc/Explore-v0`` as ``bench_ppo_throughput.py --mapper gpocc
  --keyframe-every 4`` builds it (64 px, the learned mapper, reward ``both``), random actions:
  render, mapper, metrics, reward; the whole of a rollout worker's work.

Usage:
    .venv/bin/python benchmarks/bench_core_contention.py [--workloads alu stream keyframe] [--processes 2] [--seconds 8]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np
import torch

WORKLOADS: tuple[str, ...] = ("alu", "stream", "keyframe", "env_step")


def _default_checkpoint() -> str:
    """The env's default learned mapper checkpoint (imported here: perception loads in the worker)."""
    from perception.default_checkpoint import DEFAULT_CHECKPOINT

    return str(DEFAULT_CHECKPOINT)


def _make(workload: str):
    """A callable doing one iteration of ``workload`` (built once per process, outside the timing)."""
    torch.set_num_threads(1)
    if workload == "alu":
        a = np.random.default_rng(0).random((48, 48), dtype=np.float32)

        def alu() -> None:
            b = a
            for _ in range(200):
                b = (b @ a) * np.float32(0.02)

        return alu
    if workload == "stream":
        x = np.ones(16 * 1024 * 1024, dtype=np.float32)  # 64 MB, past the 32 MB L3
        return lambda: float(x.sum())
    if workload == "keyframe":
        from perception.checkpoints import load_checkpoint

        model = load_checkpoint(_default_checkpoint()).model.eval()
        gen = torch.Generator().manual_seed(0)
        images = torch.rand(1, 1, 3, 64, 64, generator=gen)
        k = torch.tensor([[32.0, 0.0, 32.0], [0.0, 32.0, 32.0], [0.0, 0.0, 1.0]]).expand(1, 1, 3, 3)
        pose = torch.eye(4).expand(1, 1, 4, 4).clone()
        pose[..., 2, 3] = 1.5
        depth = 1.0 + 3.0 * torch.rand(1, 1, 64, 64, generator=gen)

        def keyframe() -> None:
            with torch.no_grad():
                model.stream_step(images, k, pose, depth, window=2)

        return keyframe
    if workload == "env_step":
        from agents.env_factory import EnvSpec, ScenePoolSpec, make_env

        spec = EnvSpec(
            image_size=64,
            max_episode_steps=250,
            mapper="gpocc",
            mapper_checkpoint=_default_checkpoint(),
            mapper_keyframe_every=4,
            reward="both",
        )
        env = make_env(spec, ScenePoolSpec(split="train", count=2))
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        for _ in range(8):  # past the first keyframe and the renderer's start-up
            env.step(int(rng.integers(3)))

        def env_step() -> None:
            for _ in range(4):  # one keyframe period
                _, _, terminated, truncated, _ = env.step(int(rng.integers(3)))
                if terminated or truncated:
                    env.reset()

        return env_step
    raise ValueError(f"bench_core_contention: unknown workload {workload!r}; known: {WORKLOADS}")


def _run(workload: str, seconds: float, start: float, out: mp.Queue) -> None:
    step = _make(workload)
    step()  # warm-up
    while time.time() < start:  # every process starts timing at the same moment
        time.sleep(0.001)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        step()
        n += 1
    out.put((time.perf_counter() - t0) / n)


def seconds_per_iteration(workload: str, processes: int, seconds: float) -> list[float]:
    """Each process's mean seconds per iteration when ``processes`` run ``workload`` at once."""
    ctx = mp.get_context("spawn")
    out: mp.Queue = ctx.Queue()
    start = time.time() + 8.0  # time for every process to import torch and build its workload
    procs = [ctx.Process(target=_run, args=(workload, seconds, start, out)) for _ in range(processes)]
    for p in procs:
        p.start()
    times = [out.get() for _ in procs]
    for p in procs:
        p.join()
    return times


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--workloads", nargs="+", default=list(WORKLOADS), choices=WORKLOADS)
    p.add_argument("--processes", type=int, default=2)
    p.add_argument("--seconds", type=float, default=8.0, help="timed seconds per run")
    args = p.parse_args()
    print(f"{os.cpu_count()} CPUs; each process on one torch / BLAS thread; {args.seconds:.0f} s per run")
    print(
        f"| workload | 1 process, ms / iteration | {args.processes} at once, ms / iteration (mean) | slowdown | speedup of {args.processes} |"
    )
    print("| --- | --- | --- | --- | --- |")
    for w in args.workloads:
        solo = seconds_per_iteration(w, 1, args.seconds)[0]
        many = float(np.mean(seconds_per_iteration(w, args.processes, args.seconds)))
        print(
            f"| {w} | {1000 * solo:.2f} | {1000 * many:.2f} | {many / solo:.2f}x | {args.processes * solo / many:.2f}x |"
        )


if __name__ == "__main__":
    main()
