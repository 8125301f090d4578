"""Rendering speed: SceneRenderer (both backends) vs the same merged meshes rendered bare through pyrender.

Prints frames per second of ``SceneRenderer.render`` with the ``"direct"`` backend (the default)
and the ``"pyrender"`` backend for RGB + depth, labels, depth only and RGB + depth + labels; of a
bare pyrender scene holding the same merged meshes (same flags, camera and light) rendered with
``OffscreenRenderer.render``; and the time ratio of each backend's RGB + depth to the bare figure
(target <= 1.5). Targets: ratio <= 1.5 and >= 150 frames/s at 128 x 128 for a
furnished room (RGB + depth, default backend); RGB + depth + labels fast enough for >= 100 env
steps/s (the render was ~24 ms of a step with pyrender).

Usage:
    PYOPENGL_PLATFORM=egl .venv/bin/python benchmarks/bench_render.py [--frames 300] [--size 128] [--scene apartment]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time
from typing import NamedTuple

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np

from gpocc_env.core.camera import opencv_to_opengl_pose, pose_from_yaw_pitch
from gpocc_env.render import RenderConfig, SceneRenderer
from gpocc_env.render.gl_scene import build_color_scene
from gpocc_env.scenes import load_bundled_scene
from gpocc_env.scenes.scene import SemanticScene

BACKENDS: tuple[str, ...] = ("direct", "pyrender")


def furnished_scene() -> SemanticScene:
    """The procedural generator's scene 0 when it exists, else the analytic box room."""
    try:
        from gpocc_env.scenes import generate_scene  # type: ignore[attr-defined]

        return generate_scene(0)
    except ImportError:
        from gpocc_env.render.demo_room import box_room_scene

        return box_room_scene(furnished=True)


def tour_poses(scene: SemanticScene, n: int) -> list[np.ndarray]:
    """``n`` poses turning on the spot at the centre of the scene's floor, 1.3 m above it."""
    lo, hi = scene.bounds
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, scene.floor_z + 1.3])
    return [pose_from_yaw_pitch(centre, 2 * math.pi * i / n, -0.15) for i in range(n)]


class Rate(NamedTuple):
    """Frames per second by wall clock and by this process's CPU time.

    With ``LP_NUM_THREADS=0`` all GL work runs on the calling thread, so the CPU-time rate is what
    a quiet core would give even when other jobs load the machine.
    """

    wall: float
    cpu: float

    def __str__(self) -> str:
        return f"{self.wall:8.1f} frames/s  (cpu time: {self.cpu:8.1f} frames/s)"


def fps(fn, poses: list[np.ndarray], repeats: int = 3) -> Rate:
    """Best-of-``repeats`` frames per second of ``fn(pose)`` over ``poses``."""
    fn(poses[0])  # warm-up: context, shader compilation, buffer upload
    best_wall = best_cpu = math.inf
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for p in poses:
            fn(p)
        best_wall = min(best_wall, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return Rate(len(poses) / best_wall, len(poses) / max(best_cpu, 1e-9))


def ground_truth_ms(scene: SemanticScene, renderer: SceneRenderer, poses: list[np.ndarray]) -> dict:
    """Milliseconds per call of the per-step ground-truth functions (best of 3 over ``poses``)."""
    from gpocc_env.voxels import (
        frustum_mask,
        local_grid_for_pose,
        observed_mask,
        sample_local_grid,
        voxelize_scene,
    )

    t0 = time.perf_counter()
    occ = voxelize_scene(scene, cache=False)
    voxelize_ms = 1000 * (time.perf_counter() - t0)
    depths = [renderer.render(p, ("depth",)).depth for p in poses]
    locals_ = [local_grid_for_pose(p, scene.floor_z) for p in poses]
    intr = renderer.intrinsics

    def best_ms(fn) -> float:
        best = math.inf
        for _ in range(3):
            t = time.perf_counter()
            for i in range(len(poses)):
                fn(i)
            best = min(best, time.perf_counter() - t)
        return 1000 * best / len(poses)

    return {
        "grid": occ.grid.shape,
        "voxels": occ.grid.num_voxels,
        "voxelize": voxelize_ms,
        "observed": best_ms(lambda i: observed_mask(occ.grid, depths[i], intr, poses[i])),
        "frustum": best_ms(lambda i: frustum_mask(locals_[i], intr, poses[i])),
        "sample": best_ms(lambda i: sample_local_grid(occ, locals_[i])),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=300, help="frames per timed run")
    parser.add_argument("--size", type=int, default=128, help="image width = height, pixels")
    parser.add_argument("--lighting", choices=["baked", "headlight"], default="baked")
    parser.add_argument(
        "--scene",
        default=None,
        help="bundled scene name (e.g. apartment; textured); default: generated scene 0",
    )
    parser.add_argument(
        "--llvmpipe-threads",
        type=int,
        default=0,
        help="Mesa llvmpipe rasterizer threads (LP_NUM_THREADS when unset; 0 = fork-safe default)",
    )
    args = parser.parse_args()

    import pyrender

    scene = furnished_scene() if args.scene is None else load_bundled_scene(args.scene)
    config = RenderConfig(
        width=args.size, height=args.size, lighting=args.lighting, llvmpipe_threads=args.llvmpipe_threads
    )
    poses = tour_poses(scene, args.frames)
    renderers = {b: SceneRenderer(scene, dataclasses.replace(config, backend=b)) for b in BACKENDS}
    rates: dict[str, dict[str, Rate]] = {}
    for backend, r in renderers.items():
        rates[backend] = {
            "rgb+depth": fps(lambda p, r=r: r.render(p, ("rgb", "depth")), poses),
            "labels": fps(lambda p, r=r: r.render(p, ("labels",)), poses),
            "depth": fps(lambda p, r=r: r.render(p, ("depth",)), poses),
            "rgb+depth+labels": fps(lambda p, r=r: r.render(p, ("rgb", "depth", "labels")), poses),
        }
    renderer = renderers["direct"]

    # Bare pyrender: the same merged colour meshes, camera and light; no checks, no copies.
    bare_scene, cam_node, light_node = build_color_scene(renderer.merged, config)
    bare = pyrender.OffscreenRenderer(args.size, args.size)
    flags = pyrender.RenderFlags.FLAT if args.lighting == "baked" else pyrender.RenderFlags.NONE

    def bare_render(pose: np.ndarray) -> None:
        gl_pose = opencv_to_opengl_pose(pose)
        bare_scene.set_pose(cam_node, gl_pose)
        if light_node is not None:
            bare_scene.set_pose(light_node, gl_pose)
        bare.render(bare_scene, flags=flags)

    bare_fps = fps(bare_render, poses)
    # Interleave once more so all numbers see the same machine load (2 shared cores).
    for backend, r in renderers.items():
        again = fps(lambda p, r=r: r.render(p, ("rgb", "depth")), poses)
        first = rates[backend]["rgb+depth"]
        rates[backend]["rgb+depth"] = Rate(max(first.wall, again.wall), max(first.cpu, again.cpu))
    again = fps(bare_render, poses)
    bare_fps = Rate(max(bare_fps.wall, again.wall), max(bare_fps.cpu, again.cpu))
    gt_ms = ground_truth_ms(scene, renderer, poses[:60])
    used = {b: r.backend for b, r in renderers.items()}
    for r in renderers.values():
        r.close()

    print(
        f"scene {scene.name!r}: {renderer.merged.num_triangles} triangles in "
        f"{len(renderer.merged.color_batches)} colour batches, {len(renderer.merged.label_batches)} classes"
    )
    print(
        f"image {args.size}x{args.size}, lighting {args.lighting}, {args.frames} frames, best of 3, "
        f"LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS')}"
    )
    print(f"(b) bare pyrender rgb+depth      : {bare_fps}")
    for backend, r in rates.items():
        ours = r["rgb+depth"]
        note = "" if used[backend] == backend else f" (fell back to {used[backend]!r})"
        print(f"(a) SceneRenderer backend {backend!r}{note}:")
        print(f"    rgb+depth                    : {ours}")
        print(
            f"    time ratio (a)/(b)           : {bare_fps.wall / ours.wall:8.2f}  "
            f"(cpu time: {bare_fps.cpu / ours.cpu:.2f}; target <= 1.5)"
        )
        print(f"    labels                       : {r['labels']}")
        print(f"    depth only                   : {r['depth']}")
        print(f"    rgb+depth+labels             : {r['rgb+depth+labels']}")
    ours = rates["direct"]["rgb+depth"]
    print(
        f"    target >= 150 frames/s rgb+depth, default backend (wall clock): "
        f"{'met' if ours.wall >= 150 else 'NOT met'}"
    )
    print(f"ground truth per step (scene grid {gt_ms['grid']}, {gt_ms['voxels']} voxels), best of 3:")
    print(f"    observed_mask (scene grid)   : {gt_ms['observed']:8.2f} ms   (target < 5)")
    print(f"    frustum_mask (60x60x36 local): {gt_ms['frustum']:8.2f} ms")
    print(f"    sample_local_grid            : {gt_ms['sample']:8.2f} ms")
    print(f"    voxelize_scene (uncached)    : {gt_ms['voxelize'] / 1000:8.2f} s")


if __name__ == "__main__":
    main()
