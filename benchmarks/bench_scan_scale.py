"""Scale of a real-sized scan: load time and peak memory, first reset, reset from the disk caches.

Generates a ScanNet-layout scan of an apartment (``<name>_vh_clean_2.labels.ply`` with NYU40 vertex
labels + ``<name>_vh_clean_2.ply`` with photo colours) of at least ``--faces`` triangles: floor,
ceiling and walls tessellated like a reconstruction, furniture boxes, every vertex jittered by a
few millimetres. Then, each in a fresh Python process (so that peak memory is the load's own):

1. ``load``: ``load_scene_file`` of the labels file (wall time, peak RSS of the process);
2. ``first reset``: ``gym.make(scene=<the loaded scene>)`` and ``reset`` with empty disk caches
   (ground truth, navigation grid, renderer);
3. ``cached reset``: a new process loads the scan again and resets a new env: ground truth and
   navigation grid come from the disk caches. Measured twice: the process's first reset (GL
   start-up and imports included, printed) and, after clearing every in-memory cache and loading
   the scan again, the reset of a new env in that running process (the figure held to the bar).

A third process times the two big pieces of a first reset alone (ground-truth voxelisation, the
collision raster). Bars (the issue's): load <= 3 s and <= 1 GB peak; first reset <= 5 s; cached reset <= 0.5 s.

Usage:
    PYOPENGL_PLATFORM=egl OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_scan_scale.py [--faces 300000]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BARS = {"load_s": 3.0, "load_peak_gb": 1.0, "first_reset_s": 5.0, "cached_reset_s": 0.5}
NYU = {"wall": 1, "floor": 2, "cabinet": 3, "bed": 4, "chair": 5, "sofa": 6, "table": 7, "ceiling": 22}


def _grid(origin, u, v, step):
    nu = max(1, round(float(np.linalg.norm(u)) / step))
    nv = max(1, round(float(np.linalg.norm(v)) / step))
    i, j = np.meshgrid(np.arange(nu + 1), np.arange(nv + 1), indexing="ij")
    verts = np.asarray(origin) + i.reshape(-1, 1) / nu * np.asarray(u) + j.reshape(-1, 1) / nv * np.asarray(v)
    idx = (i * (nv + 1) + j)[:-1, :-1].reshape(-1)
    a, b, c, d = idx, idx + nv + 1, idx + nv + 2, idx + 1
    return verts, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def _box(lo, hi, step):
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
    return [
        _grid([x0, y0, z1], [dx, 0, 0], [0, dy, 0], step),
        _grid([x0, y0, z0], [0, 0, dz], [dx, 0, 0], step),
        _grid([x0, y1, z0], [dx, 0, 0], [0, 0, dz], step),
        _grid([x0, y0, z0], [0, dy, 0], [0, 0, dz], step),
        _grid([x1, y0, z0], [0, 0, dz], [0, dy, 0], step),
    ]


def make_scan(folder: Path, faces: int, seed: int = 0) -> Path:
    """Write the scan (see the module docstring); returns the labels file."""
    rng = np.random.default_rng(seed)
    sx, sy, sz = 12.0, 9.0, 2.7
    step = 0.12
    while True:
        pieces = [("floor", _grid([0, 0, 0], [sx, 0, 0], [0, sy, 0], step)),
                  ("ceiling", _grid([0, 0, sz], [0, sy, 0], [sx, 0, 0], step)),
                  ("wall", _grid([0, 0, 0], [0, 0, sz], [sx, 0, 0], step)),
                  ("wall", _grid([0, sy, 0], [sx, 0, 0], [0, 0, sz], step)),
                  ("wall", _grid([0, 0, 0], [0, sy, 0], [0, 0, sz], step)),
                  ("wall", _grid([sx, 0, 0], [0, 0, sz], [0, sy, 0], step)),
                  ("wall", _grid([6, 0, 0], [0, 0, sz], [0, 5.5, 0], step)),
                  ("wall", _grid([6.1, 0, 0], [0, 5.5, 0], [0, 0, sz], step))]  # fmt: skip
        furniture = rng.choice(["table", "chair", "sofa", "bed", "cabinet"], size=24)
        for name in furniture:
            size = {"table": (1.2, 0.8, 0.75), "chair": (0.45, 0.45, 0.9), "sofa": (2.0, 0.9, 0.8),
                    "bed": (2.0, 1.6, 0.55), "cabinet": (1.0, 0.5, 1.8)}[name]  # fmt: skip
            x, y = rng.uniform([0.3, 0.3], [sx - size[0] - 0.3, sy - size[1] - 0.3])
            pieces += [(name, g) for g in _box([x, y, 0.0], [x + size[0], y + size[1], size[2]], step / 1.5)]
        n = sum(len(f) for _, (_, f) in pieces)
        if n >= faces:
            break
        step *= 0.97
    verts, tris, labels, offset = [], [], [], 0
    for name, (v, f) in pieces:
        verts.append(v)
        tris.append(f + offset)
        labels.append(np.full(len(v), NYU[name], dtype="<u2"))
        offset += len(v)
    v = np.concatenate(verts) + rng.normal(scale=0.003, size=(offset, 3))
    f, lab = np.concatenate(tris), np.concatenate(labels)
    colors = rng.integers(40, 220, size=(len(v), 3)).astype(np.uint8)
    folder.mkdir(parents=True, exist_ok=True)
    _write(folder / "scene0999_00_vh_clean_2.ply", v, f, colors, None)
    return _write(folder / "scene0999_00_vh_clean_2.labels.ply", v, f, colors // 2, lab)


def _write(path: Path, v, f, colors, labels) -> Path:
    props = ["property float x", "property float y", "property float z",
             "property uchar red", "property uchar green", "property uchar blue"]  # fmt: skip
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
    if labels is not None:
        props.append("property ushort label")
        fields.append(("label", "<u2"))
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(v)}", *props,
              f"element face {len(f)}", "property list uchar int vertex_indices", "end_header"]  # fmt: skip
    rec = np.empty(len(v), dtype=np.dtype(fields))
    rec["x"], rec["y"], rec["z"] = v[:, 0], v[:, 1], v[:, 2]
    rec["red"], rec["green"], rec["blue"] = colors[:, 0], colors[:, 1], colors[:, 2]
    if labels is not None:
        rec["label"] = labels
    frec = np.empty(len(f), dtype=np.dtype([("n", "u1"), ("i", "<i4", (3,))]))
    frec["n"], frec["i"] = 3, f
    with open(path, "wb") as out:
        out.write(("\n".join(header) + "\n").encode())
        out.write(rec.tobytes())
        out.write(frec.tobytes())
    return path


def _child(phase: str, path: str) -> dict:
    """One measured phase in this (fresh) process; prints a JSON line."""
    import warnings

    warnings.simplefilter("ignore")
    import gymnasium as gym

    import gpocc_env  # noqa: F401
    from gpocc_env.scenes.loaders import load_scene_file

    base_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    t0 = time.perf_counter()
    scene = load_scene_file(path)
    if phase == "parts":  # the two big pieces of a first reset, alone and uncached
        from gpocc_env.agent import AgentConfig
        from gpocc_env.agent.collision import obstacle_raster
        from gpocc_env.voxels.scene_grid import _voxelize, scene_grid_spec

        t0 = time.perf_counter()
        _voxelize(scene, scene_grid_spec(scene))
        voxelize_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        obstacle_raster(scene, AgentConfig())
        return {"voxelize_s": voxelize_s, "raster_s": time.perf_counter() - t0}
    out = {"load_s": time.perf_counter() - t0, "load_peak_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
           "rss_before_load_gb": base_rss, "faces": int(sum(len(p.mesh.faces) for p in scene.parts))}  # fmt: skip
    make = {"mapper": "oracle", "camera": {"width": 128, "height": 128}}
    env = gym.make("GPOcc/Explore-v0", scene=scene, **make)
    t0 = time.perf_counter()
    env.reset(seed=0)
    out[f"{phase}_reset_s"] = time.perf_counter() - t0
    if phase == "cached":  # a process already running (GL up, modules imported) meets the scan again
        env.close()
        from gpocc_env.agent import collision
        from gpocc_env.envs import scene_source
        from gpocc_env.voxels import cache

        cache.memory_clear()
        scene_source._GT_CACHE.clear()
        collision._CACHE.clear()
        scene = load_scene_file(path)
        env = gym.make("GPOcc/Explore-v0", scene=scene, **make)
        t0 = time.perf_counter()
        env.reset(seed=0)
        out["warm_cached_reset_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    env.reset(seed=1)
    out["same_env_reset_s"] = time.perf_counter() - t0
    out["peak_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    env.close()
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--faces", type=int, default=300_000)
    parser.add_argument("--child", nargs=2, metavar=("PHASE", "PATH"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(_child(*args.child)))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        path = make_scan(Path(tmp) / "scan", args.faces)
        print(
            f"generated {path.name} in {time.perf_counter() - t0:.1f} s ({path.stat().st_size / 2**20:.1f} MiB)"
        )
        env = {**os.environ, "GPOCC_CACHE": str(Path(tmp) / "cache"), "OMP_NUM_THREADS": "1"}
        env.setdefault("PYOPENGL_PLATFORM", "egl")
        results = {}
        for phase in ("first", "cached", "parts"):
            run = subprocess.run([sys.executable, __file__, "--child", phase, str(path)], env=env,
                                 capture_output=True, text=True, check=True)  # fmt: skip
            results[phase] = json.loads(run.stdout.strip().splitlines()[-1])
    first, cached, parts = results["first"], results["cached"], results["parts"]
    figures = {"load_s": first["load_s"], "load_peak_gb": first["load_peak_gb"],
               "first_reset_s": first["first_reset_s"], "cached_reset_s": cached["warm_cached_reset_s"]}  # fmt: skip
    print(f"machine: {platform.machine()} {os.cpu_count()} cores, {platform.python_version()}")
    print(f"scan: {first['faces']:,} faces (ScanNet layout, NYU40 labels)")
    for key, value in figures.items():
        unit = "GB" if key.endswith("gb") else "s"
        verdict = "ok" if value <= BARS[key] else "NOT MET"
        print(f"{key:15s} {value:7.2f} {unit}  (bar <= {BARS[key]} {unit}: {verdict})")
    print(f"(process RSS before the load {first['rss_before_load_gb']:.2f} GB; peak of the first-reset process "
          f"{first['peak_gb']:.2f} GB; second reset of the same env {first['same_env_reset_s']:.3f} s; the "
          f"cached process's load {cached['load_s']:.2f} s; cached_reset_s is a running process's reset of the "
          f"reloaded scan, memory caches cleared; the first reset of a fresh process from the disk caches, GL "
          f"start-up included, took {cached['cached_reset_s']:.2f} s)")  # fmt: skip
    print(f"(alone and uncached: ground-truth voxelisation {parts['voxelize_s']:.2f} s, collision raster "
          f"{parts['raster_s']:.2f} s; a reset runs them side by side)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
