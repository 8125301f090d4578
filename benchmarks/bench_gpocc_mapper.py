"""A 500-step frontier episode of ``GPOcc/Explore-v0`` with the learned mapper in the loop, and its split.

    .venv/bin/python benchmarks/bench_gpocc_mapper.py [--steps 500] [--scenes apartment,val:0,val:1,val:2]
        [--threads 2] [--render-every 10] [--torch-profile 0] [--mapper-kwargs '{}']

Per scene: ``mapper="gpocc"`` (the shipped default checkpoint and its calibrated settings), one
128 x 128 camera, the default observation keys, ``info_metrics=True`` (IoU / mIoU every step) and
the occupancy reward on, driven by the frontier agent (seeded), no reset inside the episode.

Printed per scene:
- env steps/s over the whole episode (``env.step`` wall time, everything the step does included);
- ms/step of each part in the windows of steps 50-100 and 450-500 (the growth ratio of the step):
  ``render`` (RGB-D of the camera), ``coverage`` (the GL trace of the ground-truth coverage),
  ``mapper/model`` (the model's streaming forward), ``mapper/memory`` (fusion into the Gaussian
  memory), ``mapper/field`` (the running occupancy field), ``mapper/frustum`` (observed evidence),
  ``observation`` (the map etc.), ``scores`` (the occupancy reward's scene IoU and the IoU / mIoU /
  scene IoU of ``info``); ``other`` is the rest of ``env.step`` (the agent's motion, coverage
  statistics, the mapper's bookkeeping);
- ``env.render()`` (camera | mapper map | ground truth), timed every ``--render-every`` steps, outside
  the step figures;
- the memory's size against its bound (bounded mode: at most ``cell_budget`` Gaussians per
  0.08 m cell that holds a mean, each such cell being an observed voxel), the current and peak RSS
  (each scene runs in a process of its own, so the peak is that of one episode; ``--in-process``
  runs them all in this one).

``--torch-profile N`` also prints torch.profiler's top operators over N steps of the second window.
Figures are wall-clock (``time.perf_counter``); a busy machine inflates them.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import resource
import statistics
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

PARTS = (
    "render",
    "coverage",
    "mapper/model",
    "mapper/memory",
    "mapper/field",
    "mapper/frustum",
    "observation",
    "scores",
)


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


class StepTimer:
    """Wraps callables so that each call's wall time adds to the current step's record."""

    def __init__(self) -> None:
        self.current: dict[str, float] = defaultdict(float)
        self._open: set[str] = set()  # names being timed: a nested call of the same name is not added

    def wrap(self, fn: Callable[..., Any], name: str) -> Callable[..., Any]:
        @functools.wraps(fn)
        def timed(*args: Any, **kwargs: Any) -> Any:
            if name in self._open:
                return fn(*args, **kwargs)
            self._open.add(name)
            t = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.current[name] += time.perf_counter() - t
                self._open.discard(name)

        return timed

    def take(self) -> dict[str, float]:
        out, self.current = dict(self.current), defaultdict(float)
        return out


def _instrument(env: Any, timer: StepTimer) -> None:
    """Time the parts of a step (instance attributes only; the env's code is unchanged)."""
    import perception.mapping.gpocc_mapper as gm

    base = env.unwrapped
    mapper = base.mapper
    world = base.episode.world  # the scene's renderer and frame trace (gpocc_env/envs/episode.py)
    targets = [
        (world.renderer, "render", "render"),
        (world.trace, "record_captured", "coverage"),
        (mapper.model, "stream_step", "mapper/model"),
        (mapper.memory, "update", "mapper/memory"),
        (getattr(mapper, "field", None), "update", "mapper/field"),  # absent before the running field
        (gm, "frustum_observed_indices", "mapper/frustum"),
        (base, "_observation", "observation"),
        (base, "metrics", "scores"),
        (base, "_scene_iou", "scores"),
    ]
    for owner, attr, name in targets:
        if owner is not None and callable(getattr(owner, attr, None)):
            setattr(owner, attr, timer.wrap(getattr(owner, attr), name))


def _window(records: list[dict[str, float]], lo: int, hi: int) -> dict[str, float]:
    """Mean ms/step of each part (and ``step``, ``other``) over steps ``lo < s <= hi``."""
    rows = records[lo:hi]
    out = {name: 1e3 * statistics.mean(r.get(name, 0.0) for r in rows) for name in (*PARTS, "step")}
    out["other"] = out["step"] - sum(out[p] for p in PARTS)  # the parts are disjoint
    return out


def run_scene(scene: str, steps: int, render_every: int, torch_profile: int, mapper_kwargs: dict) -> dict:
    import gymnasium as gym
    import numpy as np
    from tqdm import tqdm

    import gpocc_env  # noqa: F401  (registers the env ids)
    import perception.mapping.gpocc_mapper as gm
    from agents.scripted import FrontierAgent

    frustum = gm.frustum_observed_indices
    env = gym.make(
        "GPOcc/Explore-v0",
        render_mode="rgb_array",
        mapper="gpocc",
        mapper_kwargs=mapper_kwargs,
        camera={"width": 128, "height": 128, "num_cameras": 1},
        info_metrics=True,
        reward={"occupancy": 1.0},
        max_episode_steps=steps + 1,
    )
    try:
        rss0 = _rss_mb()
        obs, info = env.reset(seed=0, options={"scene": scene})
        base = env.unwrapped
        agent = FrontierAgent(seed=0)
        timer = StepTimer()
        _instrument(env, timer)
        records: list[dict[str, float]] = []
        renders: list[float] = []
        sizes: dict[int, dict[str, float]] = {}
        last_step = None
        bar = tqdm(range(1, steps + 1), desc=f"{scene}", unit="step", mininterval=2.0)
        for step in bar:
            action = agent.act(obs, info)
            profiling = torch_profile and steps - torch_profile < step <= steps
            if profiling and step == steps - torch_profile + 1:
                from torch.profiler import ProfilerActivity, profile

                prof = profile(activities=[ProfilerActivity.CPU])
                prof.__enter__()
            t = time.perf_counter()
            obs, _, terminated, truncated, info = env.step(action)
            dt = time.perf_counter() - t
            rec = timer.take()
            rec["step"] = dt
            records.append(rec)
            if render_every and step % render_every == 0:
                t = time.perf_counter()
                env.render()
                renders.append(time.perf_counter() - t)
            if step in (100, steps) or step == steps // 2:
                mapper = base.mapper
                idx, inside = base.ground_truth.grid.world_to_index(mapper.memory.means.double().numpy())
                flat = np.ravel_multi_index(idx[inside].T, base.ground_truth.grid.shape)
                _, per_cell = np.unique(flat, return_counts=True)
                sizes[step] = {
                    "gaussians": len(mapper.memory),
                    "outside_the_grid": int((~inside).sum()),
                    "cells_with_a_mean": len(per_cell),
                    "max_per_cell": int(per_cell.max()) if per_cell.size else 0,
                    "observed_voxels": int(mapper.observed().sum()),
                    "rss_mb": round(_rss_mb(), 1),
                }
            last_step = step
            bar.set_postfix(ms=f"{1e3 * dt:.0f}", gaussians=len(base.mapper.memory), refresh=False)
            if terminated or truncated:
                break
        if torch_profile:
            prof.__exit__(None, None, None)
            print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=12))
        n = len(records)
        total = sum(r["step"] for r in records)
        early = _window(records, min(50, n // 2), min(100, n))
        late = _window(records, max(n - 50, 0), n)
        budget = base.mapper.config.memory.cell_budget
        result = {
            "scene": scene,
            "steps": last_step,
            "steps_per_s": n / total,
            "mean_step_ms": 1e3 * total / n,
            "window_50_100": early,
            "window_last_50": late,
            "growth_late_vs_early": late["step"] / early["step"],
            "render_ms_median": 1e3 * statistics.median(renders) if renders else None,
            "render_ms_max": 1e3 * max(renders) if renders else None,
            "sizes": sizes,
            "cell_budget": budget,
            "rss_start_mb": round(rss0, 1),
            "peak_rss_mb": round(_peak_rss_mb(), 1),
            "iou": info.get("iou"),
            "miou": info.get("miou"),
            "explored_ratio": info.get("explored_ratio"),
            "keyframes": int(base.mapper.keyframes),
            "mapper_steps": int(base.mapper.steps),
        }
        _print(result)
        return result
    finally:
        gm.frustum_observed_indices = frustum
        env.close()


def _print(r: dict) -> None:
    print(
        f"\nscene {r['scene']}: {r['steps']} steps, {r['steps_per_s']:.2f} env steps/s "
        f"(mean {r['mean_step_ms']:.1f} ms/step); step time at the last 50 / steps 50-100: "
        f"{r['growth_late_vs_early']:.2f}x; explored {r['explored_ratio']:.2f}, "
        f"IoU {100 * r['iou']:.1f} / mIoU {100 * r['miou']:.1f} on the observed voxels; "
        f"{r['keyframes']} of the {r['mapper_steps']} steps integrated (keyframes)"
    )
    print(f"  {'part':16s} {'steps 50-100':>14s} {'last 50':>10s}   (ms/step)")
    for name in (*PARTS, "other", "step"):
        print(f"  {name:16s} {r['window_50_100'][name]:14.1f} {r['window_last_50'][name]:10.1f}")
    if r["render_ms_median"] is not None:
        print(f"  env.render(): median {r['render_ms_median']:.1f} ms, max {r['render_ms_max']:.1f} ms")
    for step, s in r["sizes"].items():
        inside = s["gaussians"] - s["outside_the_grid"]
        print(
            f"  step {step}: {s['gaussians']} memory Gaussians ({s['outside_the_grid']} outside the scene grid); "
            f"the {inside} inside hold {s['cells_with_a_mean']} voxels, at most {s['max_per_cell']} in one "
            f"(bound {r['cell_budget']}); {s['observed_voxels']} observed voxels "
            f"({inside / max(s['observed_voxels'], 1):.2f} Gaussians per observed voxel); RSS {s['rss_mb']} MB"
        )
    print(f"  RSS at start {r['rss_start_mb']} MB, peak of the process so far {r['peak_rss_mb']} MB")


def _run_in_subprocess(scene: str) -> dict:
    """This script on ``scene`` alone, in a fresh process (its output passes through); its figures."""
    import subprocess
    import sys
    import tempfile

    argv, skip = [], False
    for a in sys.argv[1:]:  # the same flags, with this one scene and a JSON file of its own
        if skip:
            skip = False
        elif a in ("--scenes", "--json"):
            skip = True
        elif not a.startswith(("--scenes=", "--json=")):
            argv.append(a)
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "scene.json")
        cmd = [sys.executable, __file__, *argv, "--scenes", scene, "--json", out]
        subprocess.run(cmd, check=True)
        with open(out) as f:
            return json.load(f)[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--scenes", default="apartment,val:0,val:1,val:2")
    parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's)")
    parser.add_argument("--render-every", type=int, default=10)
    parser.add_argument("--torch-profile", type=int, default=0, help="profile the last N steps")
    parser.add_argument("--mapper-kwargs", default="{}", help="JSON object of GPOccMapperConfig fields")
    parser.add_argument("--json", default=None, help="also write the figures to this file")
    parser.add_argument(
        "--in-process",
        action="store_true",
        help="run every scene in this process (default: one process each)",
    )
    args = parser.parse_args()
    try:
        mapper_kwargs = json.loads(args.mapper_kwargs)
    except json.JSONDecodeError as e:
        parser.error(f"--mapper-kwargs: not a JSON object ({e})")
    import torch

    if args.threads is not None:
        torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, {os.cpu_count()} cpus")
    scenes = args.scenes.split(",")
    if len(scenes) == 1 or args.in_process:
        results = [
            run_scene(s, args.steps, args.render_every, args.torch_profile, mapper_kwargs) for s in scenes
        ]
    else:  # one process per scene: its peak RSS is that of one episode, from a fresh start
        results = [_run_in_subprocess(s) for s in scenes]
    if len(results) > 1:
        rate = statistics.mean(r["steps_per_s"] for r in results)
        print(f"\nmean over {len(results)} scenes: {rate:.2f} env steps/s")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
