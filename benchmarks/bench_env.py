"""Env speed: ``GPOcc/Explore-v0`` steps/s with the oracle mapper vs Farama's MiniWorld, same resolution.

    .venv/bin/python benchmarks/bench_env.py [--steps 500] [--size 128] [--scene apartment]

Ours: 128 x 128 RGB-D + the 64 x 64 map observation, oracle mapper (renders RGB, depth and labels,
traces them on the scene grid, updates coverage and the map), random discrete actions, no episode
resets inside the timed loop; once with the label image (default) and once with ``label_source=
"ground_truth"``, on the bundled scene (default: the furnished four-room apartment, ~3.7k
triangles), and once on an empty 8 x 8 m box room (74 triangles), the geometry of
MiniWorld-OneRoom. Also printed: the renderer alone on the same poses.

MiniWorld (``MiniWorld-OneRoom-v0``, ``obs_width = obs_height = size``, RGB only) runs in a venv of
its own, ``benchmarks/.venv-miniworld`` (created and filled with ``pip install miniworld`` on the
first run), in a subprocess with ``PYOPENGL_PLATFORM=egl`` and ``pyglet.options["headless"] = True``
set before MiniWorld imports pyglet's GL (pyglet's EGL path, no X display).
Figures are wall-clock (``time.perf_counter``) on this machine; a busy machine lowers both.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

ROOT = Path(__file__).resolve().parent
MINIWORLD_VENV = ROOT / ".venv-miniworld"

MINIWORLD_SCRIPT = r"""
import json, sys, time
import gymnasium as gym
import pyglet

pyglet.options["headless"] = True  # EGL, no X display; must precede miniworld's first pyglet.gl import
import miniworld  # noqa: F401  (registers MiniWorld-*)
import numpy as np

steps, size, warmup = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
env = gym.make("MiniWorld-OneRoom-v0", obs_width=size, obs_height=size, max_episode_steps=10**9)
obs, _ = env.reset(seed=0)
rng = np.random.default_rng(0)
n_act = env.action_space.n
for _ in range(warmup):
    env.step(int(rng.integers(3)))
t = time.perf_counter()
for _ in range(steps):
    obs, r, term, trunc, _ = env.step(int(rng.integers(3)))  # turn left / right / forward
    if term or trunc:
        env.reset()
dt = time.perf_counter() - t
print(json.dumps({"steps_per_s": steps / dt, "obs_shape": list(obs.shape), "env": "MiniWorld-OneRoom-v0"}))
"""


def bench_ours(steps: int, size: int, scene: object, warmup: int, label_source: str = "image") -> dict:
    import gymnasium as gym
    import numpy as np

    import gpocc_env  # noqa: F401

    env = gym.make(
        "GPOcc/Explore-v0",
        scene=scene,
        max_episode_steps=10**9,
        camera={"width": size, "height": size},
        observation={"keys": ("rgb", "depth", "map")},
        mapper_kwargs={"label_source": label_source},
    )
    t0 = time.perf_counter()
    env.reset(seed=0)
    setup_s = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    for _ in range(warmup):
        env.step(int(rng.integers(3)))
    poses = []
    base = env.unwrapped
    t = time.perf_counter()
    for _ in range(steps):
        obs, _, term, trunc, _ = env.step(int(rng.integers(3)))
        poses.append(base.episode.frames[0].cam_to_world)
        if term or trunc:
            env.reset()
    dt = time.perf_counter() - t
    # The renderer alone on the same poses, with the passes this oracle needs.
    renderer = base.episode.world.renderer
    modes = ("rgb", "depth", "labels") if label_source == "image" else ("rgb", "depth")
    t = time.perf_counter()
    for pose in poses:
        renderer.render(pose, modes=modes)
    render_dt = time.perf_counter() - t
    shapes = {k: list(v.shape) for k, v in obs.items()}
    env.close()
    return {
        "steps_per_s": steps / dt,
        "render_only_steps_per_s": steps / render_dt,
        "reset_s": setup_s,
        "obs": shapes,
        "scene": scene if isinstance(scene, str) else scene.name,  # type: ignore[attr-defined]
        "label_source": label_source,
    }


def ensure_miniworld_venv() -> Path:
    """The venv's python, installing miniworld into it on first use."""
    py = MINIWORLD_VENV / "bin" / "python"
    if not py.exists():
        print(f"creating {MINIWORLD_VENV} ...", flush=True)
        subprocess.run([sys.executable, "-m", "venv", str(MINIWORLD_VENV)], check=True)
    # The venv ignores itself for git (Python >= 3.13 venvs do the same).
    (MINIWORLD_VENV / ".gitignore").write_text("*\n")
    probe = subprocess.run(
        [
            str(py),
            "-c",
            "import importlib.util, sys; sys.exit(importlib.util.find_spec('miniworld') is None)",
        ],
        capture_output=True,
    )
    if probe.returncode != 0:
        print("installing miniworld into it (pip) ...", flush=True)
        subprocess.run([str(py), "-m", "pip", "install", "-q", "miniworld"], check=True)
    return py


def bench_miniworld(steps: int, size: int, warmup: int) -> dict:
    py = ensure_miniworld_venv()
    env = {**os.environ, "PYOPENGL_PLATFORM": "egl"}
    out = subprocess.run(
        [str(py), "-c", MINIWORLD_SCRIPT, str(steps), str(size), str(warmup)],
        capture_output=True,
        text=True,
        env=env,
        timeout=1800,
    )
    if out.returncode != 0:
        raise RuntimeError(f"MiniWorld run failed (exit {out.returncode}):\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--warmup", type=int, default=20)
    p.add_argument("--size", type=int, default=128, help="image side, pixels (both envs)")
    p.add_argument("--scene", default="apartment", help="bundled scene / file / 'split:index' for our env")
    p.add_argument("--no-miniworld", action="store_true", help="skip the MiniWorld comparison")
    args = p.parse_args(argv)

    result: dict = {}
    for label_source in ("image", "ground_truth"):
        ours = bench_ours(args.steps, args.size, args.scene, args.warmup, label_source)
        print(
            f"GPOcc/Explore-v0 ({ours['scene']}, oracle labels from {label_source}, {args.size}x{args.size} "
            f"RGB-D + map): {ours['steps_per_s']:.1f} steps/s (renderer alone "
            f"{ours['render_only_steps_per_s']:.1f} frames/s; first reset {ours['reset_s']:.2f} s) obs {ours['obs']}"
        )
        result[f"ours_{label_source}"] = ours
    from gpocc_env.render.demo_room import box_room_scene

    room = bench_ours(args.steps, args.size, box_room_scene(furnished=False, size=(8.0, 8.0)), args.warmup)
    print(
        f"GPOcc/Explore-v0 (empty 8 x 8 m box room, oracle labels from image, {args.size}x{args.size} RGB-D + map): "
        f"{room['steps_per_s']:.1f} steps/s (renderer alone {room['render_only_steps_per_s']:.1f} frames/s)"
    )
    result["ours_empty_room"] = room
    ours = result["ours_image"]
    if not args.no_miniworld:
        try:
            mw = bench_miniworld(args.steps, args.size, args.warmup)
        except (subprocess.CalledProcessError, RuntimeError, OSError, subprocess.TimeoutExpired) as err:
            print(f"MiniWorld: could not run: {err}")
        else:
            ratio = ours["steps_per_s"] / mw["steps_per_s"]
            ratio_gt = result["ours_ground_truth"]["steps_per_s"] / mw["steps_per_s"]
            print(f"{mw['env']} ({args.size}x{args.size} RGB): {mw['steps_per_s']:.1f} steps/s")
            ratio_room = room["steps_per_s"] / mw["steps_per_s"]
            print(
                f"ratio ours / MiniWorld: {ratio:.2f} (label image), {ratio_gt:.2f} (ground-truth labels), "
                f"{ratio_room:.2f} (empty box room)"
            )
            result.update(
                {
                    "miniworld": mw,
                    "ratio": ratio,
                    "ratio_ground_truth_labels": ratio_gt,
                    "ratio_empty_room": ratio_room,
                }
            )
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
