"""Per-step cost of ``GPOcc/Explore-v0`` with the learned mapper (``mapper="gpocc"``) and its split.

    .venv/bin/python benchmarks/bench_gpocc_mapper.py [--steps 30] [--mode both] [--threads N]

(``--scene apartment`` and ``--warmup 3`` are the defaults.)

The env runs the bundled GPOcc++ checkpoint with the observation keys ``rgb, depth, pose, map,
coverage`` and random discrete actions (seeded), no episode resets inside the timed loop. Printed:
the mean / median wall time of ``env.step`` and where it goes: the mapper's ``update`` (split into
the model's streaming forward, the Gaussian-memory fusion and the frustum evidence) and the map
observation's queries (``columns`` or ``labels`` / ``occupancy`` + ``observed``).

``--mode columns`` is the default env path (the mapper's ``columns(band)`` fast path, when the env
has the hook); ``--mode 3d`` hides ``columns`` from the env so it falls back to the whole scene grid
(``labels`` + ``observed``); ``both`` runs one then the other on the same poses. ``--threads`` sets
``torch.set_num_threads`` (default: torch's own choice); on a machine whose cores other processes
keep busy, multi-threaded torch ops wait for descheduled threads and one thread can be faster.
Figures are wall-clock (``time.perf_counter``); a busy machine inflates them.
"""

from __future__ import annotations

import argparse
import functools
import os
import statistics
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

KEYS = ("rgb", "depth", "pose", "map", "coverage")


def _timed(fn: Callable[..., Any], log: dict[str, list[float]], name: str) -> Callable[..., Any]:
    """``fn`` wrapped so that each call's wall time is appended to ``log[name]``."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            log[name].append(time.perf_counter() - t)

    return wrapper


def _instrument(mapper: Any, log: dict[str, list[float]], mode: str) -> None:
    """Time the mapper's protocol methods and the parts of ``update`` (instance attributes only)."""
    import perception.mapping.gpocc_mapper as gm

    for name in ("update", "labels", "occupancy", "observed", "columns"):
        fn = getattr(mapper, name, None)
        if callable(fn):
            setattr(mapper, name, _timed(fn, log, name))
    if mode == "3d":
        mapper.columns = None  # the env's getattr(..., "columns") then finds nothing callable
    mapper.model.stream_step = _timed(mapper.model.stream_step, log, "update/model")
    mapper.memory.update = _timed(mapper.memory.update, log, "update/memory")
    gm.frustum_observed_indices = _timed(gm.frustum_observed_indices, log, "update/frustum")


def run(mode: str, steps: int, scene: str, warmup: int) -> None:
    """Run ``steps`` timed env steps in ``mode`` and print the figures."""
    import gymnasium as gym
    import numpy as np

    import gpocc_env  # noqa: F401  (registers the env ids)
    import perception.mapping.gpocc_mapper as gm

    frustum = gm.frustum_observed_indices
    env = gym.make("GPOcc/Explore-v0", mapper="gpocc", observation={"keys": KEYS})
    try:
        env.reset(seed=0, options={"scene": scene})
        mapper = env.unwrapped.mapper
        grid = env.unwrapped._gt.grid
        rng = np.random.default_rng(0)
        for _ in range(warmup):
            env.step(int(rng.integers(env.action_space.n)))
        log: dict[str, list[float]] = defaultdict(list)
        _instrument(mapper, log, mode)
        per_step = []
        for _ in range(steps):
            action = int(rng.integers(env.action_space.n))
            t = time.perf_counter()
            env.step(action)
            per_step.append(time.perf_counter() - t)
        print(
            f"\n[{mode}] scene {scene}: grid {grid.shape} ({grid.num_voxels} voxels), "
            f"{len(mapper.memory)} memory Gaussians after {warmup + steps} steps, "
            f"{len(env.unwrapped._frames)} camera(s) {env.unwrapped._frames[0].rgb.shape[:2]}"
        )
        print(
            f"  env.step: mean {1e3 * statistics.mean(per_step):8.1f} ms, "
            f"median {1e3 * statistics.median(per_step):8.1f} ms over {steps} steps"
        )
        for name in sorted(log):
            times = log[name]
            print(
                f"  {name:16s} {len(times) / steps:4.1f} calls/step, {1e3 * sum(times) / steps:8.1f} ms/step "
                f"(median call {1e3 * statistics.median(times):7.1f} ms)"
            )
    finally:
        gm.frustum_observed_indices = frustum
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--scene", default="apartment")
    parser.add_argument("--mode", choices=("columns", "3d", "both"), default="both")
    parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's)")
    args = parser.parse_args()
    import torch

    if args.threads is not None:
        torch.set_num_threads(args.threads)

    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, {os.cpu_count()} cpus")
    for mode in ("columns", "3d") if args.mode == "both" else (args.mode,):
        run(mode, args.steps, args.scene, args.warmup)


if __name__ == "__main__":
    main()
