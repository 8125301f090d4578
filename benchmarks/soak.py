"""Soak test: does the process grow over many new scenes and many env lifetimes?

Two loops, each printing the resident set size (RSS, after a garbage collection) at its start,
middle and end, and the growth per iteration over the second half (the first iterations fill
caches that are bounded by design: 16 scene ground truths, 4 resolved scenes, the voxel LRU):

1. ``--resets`` resets of one oracle-mapper env, each on a new procedural scene (``train:i``);
2. ``--cycles`` create / reset / step / close cycles of a ``mapper="gpocc"`` env on a bundled scene.

Usage::

    PYOPENGL_PLATFORM=egl .venv/bin/python benchmarks/soak.py              # 200 resets, 50 cycles
    PYOPENGL_PLATFORM=egl .venv/bin/python benchmarks/soak.py --resets 40 --cycles 10
"""

from __future__ import annotations

import argparse
import gc
import os
import time

import gymnasium as gym

import gpocc_env  # noqa: F401  (registers the ids)

_PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_mb() -> float:
    """Resident set size of this process now, MiB (after a full garbage collection)."""
    gc.collect()
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * _PAGE / 2**20


def _report(name: str, marks: list[tuple[int, float]], seconds: float) -> None:
    (i0, r0), (i1, r1), (i2, r2) = marks
    per = (r2 - r1) / max(i2 - i1, 1)
    print(
        f"{name}: RSS start {r0:.1f} MiB (after {i0}), middle {r1:.1f} MiB (after {i1}), end {r2:.1f} MiB "
        f"(after {i2}); second half {per * 1024:+.0f} KiB per iteration; {seconds:.0f} s",
        flush=True,
    )


def soak_new_scenes(resets: int, size: int) -> None:
    env = gym.make(
        "GPOcc/Explore-v0", mapper="oracle", camera={"width": size, "height": size}, max_episode_steps=10
    )
    t0 = time.perf_counter()
    marks = [(0, rss_mb())]
    for i in range(resets):
        env.reset(seed=i, options={"scene": f"train:{i}"})
        env.step(env.action_space.sample())
        if i + 1 == resets // 2:
            marks.append((i + 1, rss_mb()))
    marks.append((resets, rss_mb()))
    env.close()
    _report(f"{resets} resets on new scenes (oracle)", marks, time.perf_counter() - t0)


def soak_gpocc_cycles(cycles: int, size: int, scene: str) -> None:
    t0 = time.perf_counter()
    marks = [(0, rss_mb())]
    for i in range(cycles):
        env = gym.make(
            "GPOcc/Explore-v0", mapper="gpocc", scene=scene, camera={"width": size, "height": size}
        )
        env.reset(seed=i)
        env.step(env.action_space.sample())
        env.close()
        del env
        if i + 1 == cycles // 2:
            marks.append((i + 1, rss_mb()))
    marks.append((cycles, rss_mb()))
    _report(f"{cycles} gpocc env create/close cycles ({scene})", marks, time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--resets", type=int, default=200, help="resets on new scenes (0: skip the loop)")
    p.add_argument("--cycles", type=int, default=50, help="gpocc env lifetimes (0: skip the loop)")
    p.add_argument("--size", type=int, default=64, help="image side, pixels")
    p.add_argument("--scene", default="studio", help="scene of the gpocc loop")
    args = p.parse_args()
    print(f"process RSS at start: {rss_mb():.1f} MiB", flush=True)
    if args.resets:
        soak_new_scenes(args.resets, args.size)
    if args.cycles:
        soak_gpocc_cycles(args.cycles, args.size, args.scene)


if __name__ == "__main__":
    main()
