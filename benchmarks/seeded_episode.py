"""Record a seeded episode of ``GPOcc/Explore-v0`` (or ``GPOcc/Drive-v0``) and compare two recordings.

A refactoring that must not change behaviour is checked by recording the same seeded episode before
and after it and comparing every observation, reward and info value exactly::

    .venv/bin/python benchmarks/seeded_episode.py record --mapper oracle --steps 50 --out before_oracle.npz
    # ... change the code ...
    .venv/bin/python benchmarks/seeded_episode.py record --mapper oracle --steps 50 --out after_oracle.npz
    .venv/bin/python benchmarks/seeded_episode.py compare before_oracle.npz after_oracle.npz

``--env GPOcc/Drive-v0`` records the driving env; ``--trace-backend numpy`` the exploration env's
numpy frame trace.

``record`` resets with ``--seed`` and steps with actions drawn from ``numpy.random.default_rng(seed)``
(the same actions whatever the code under test), ``info_metrics=True`` (IoU / mIoU every step) and
every observation key the mapper offers. ``compare`` prints the number of arrays that differ and the
largest absolute difference, and exits 1 unless the two recordings are identical.
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np


def record(
    env_id: str, mapper: str, steps: int, seed: int, out: str, trace_backend: str | None = None
) -> None:
    """Run one seeded episode and save every observation, reward and info number to ``out`` (npz)."""
    import gymnasium as gym
    import torch

    import gpocc_env  # noqa: F401  (registers the ids)

    torch.set_num_threads(1)
    kwargs: dict = {"mapper": mapper, "info_metrics": True}
    if env_id.startswith("GPOcc/Explore"):
        kwargs["observation"] = {"keys": ("rgb", "depth", "pose", "map", "occupancy", "coverage")}
        if trace_backend is not None:
            kwargs["trace_backend"] = trace_backend
    env = gym.make(env_id, **kwargs)
    rng = np.random.default_rng(seed)
    arrays: dict[str, np.ndarray] = {}

    def keep(t: int, obs: dict, reward: float, done: bool, info: dict) -> None:
        for key, value in obs.items():
            arrays[f"{t:03d}/obs/{key}"] = np.asarray(value)
        arrays[f"{t:03d}/reward"] = np.asarray(reward, dtype=np.float64)
        arrays[f"{t:03d}/done"] = np.asarray(done)
        for key, value in info.items():
            if isinstance(value, (int, float, bool, np.number)):
                arrays[f"{t:03d}/info/{key}"] = np.asarray(value)
            elif isinstance(value, dict):
                for k, v in value.items():
                    arrays[f"{t:03d}/info/{key}/{k}"] = np.asarray(v)

    obs, info = env.reset(seed=seed)
    keep(0, obs, 0.0, False, info)
    for t in range(1, steps + 1):
        obs, reward, terminated, truncated, info = env.step(_action(env, rng))
        keep(t, obs, float(reward), bool(terminated or truncated), info)
        if terminated or truncated:
            break
    env.close()
    np.savez_compressed(out, **arrays)
    print(f"{env_id} mapper={mapper} seed={seed}: {t} steps, {len(arrays)} arrays -> {out}")


def _action(env, rng: np.random.Generator):
    space = env.action_space
    if hasattr(space, "n"):
        return int(rng.integers(space.n))
    return rng.uniform(-1.0, 1.0, space.shape).astype(np.float32)


def compare(a: str, b: str) -> int:
    """Print how two recordings differ; 0 when identical."""
    x, y = np.load(a), np.load(b)
    keys_x, keys_y = set(x.files), set(y.files)
    differ, worst = [], 0.0
    for key in sorted(keys_x & keys_y):
        u, v = x[key], y[key]
        if u.shape != v.shape or u.dtype != v.dtype or not np.array_equal(u, v):
            differ.append(key)
            if u.shape == v.shape and u.dtype.kind in "fiub":
                worst = max(worst, float(np.max(np.abs(u.astype(np.float64) - v.astype(np.float64)))))
    only = sorted(keys_x ^ keys_y)
    print(
        f"{a} vs {b}: {len(keys_x & keys_y)} arrays compared, {len(differ)} differ "
        f"(max abs difference {worst:g}), {len(only)} in one file only"
    )
    for key in (differ + only)[:20]:
        print("  ", key)
    return 0 if not differ and not only else 1


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("record")
    r.add_argument("--env", default="GPOcc/Explore-v0")
    r.add_argument("--mapper", default="oracle")
    r.add_argument("--steps", type=int, default=50)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--out", required=True)
    r.add_argument(
        "--trace-backend", choices=("gl", "numpy"), help="ExploreConfig.trace_backend (default: the env's)"
    )
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    args = p.parse_args(argv)
    if args.command == "record":
        record(args.env, args.mapper, args.steps, args.seed, args.out, args.trace_backend)
        return 0
    return compare(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
