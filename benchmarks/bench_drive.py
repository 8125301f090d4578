"""``GPOcc/Drive-v0`` speed and the surround mappers' scores on held-out streets.

    .venv/bin/python benchmarks/bench_drive.py [--steps 200] [--width 176] [--height 96]
        [--eval-scenes 4] [--eval-steps 40] [--ego-grid small]

1. Speed: ``GPOcc/DriveLaneFollow-v0`` (the same env as ``Drive-v0`` with the lane follower's
   discrete actions, so that the car stays on the road for the whole run), six cameras at
   ``width x height`` (RGB, depth and labels), the oracle mapper, ``info_metrics=True`` (IoU / mIoU on
   the ego grid every step) and the occupancy reward; the scripted ``expert_action`` drives; episode
   resets inside the timed loop are excluded. Printed: steps/s, and the split of a step measured on
   its own after the run (rendering the six views with the traffic, the mapper, the ground truth,
   the scores).
2. Scores: the oracle (rendered depth and labels of the step's six views), the oracle with memory
   (static classes kept from every step so far) and the depth back-projection baseline (depth
   only, class by height) on the first ``--eval-scenes`` val
   streets, ``--eval-steps`` steps each with the same routes, every voxel of the ego grid scored
   and accumulated over all steps (SurroundOcc's protocol): IoU, mIoU and the per-class IoU in the
   paper's nuScenes table order.

The CPU time of the process (``time.process_time``; llvmpipe rasterises in the calling thread)
is printed beside the wall-clock figure: on a machine shared with other jobs the difference is the
time the step waited for a core. NumPy is kept at one BLAS thread (``OPENBLAS_NUM_THREADS=1``, set here unless set already): on this
2-core machine a multi-threaded BLAS call on small matrices waits for a busy core. Figures are
wall-clock (``time.perf_counter``); a busy machine lowers them.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import gymnasium as gym
import numpy as np

import gpocc_env  # noqa: F401  (registers the ids)
from gpocc_env.core.classes import OUTDOOR_CLASS_NAMES, OUTDOOR_NUM_CLASSES
from gpocc_env.metrics.occupancy import OccupancyMetrics


def bench_speed(steps: int, width: int, height: int, ego_grid: str) -> None:
    env = gym.make(
        "GPOcc/DriveLaneFollow-v0",
        camera={"width": width, "height": height},
        mapper="oracle",
        ego_grid=ego_grid,
    )
    env.reset(seed=0)
    u = env.unwrapped
    for _ in range(3):  # warm-up: GL contexts, caches
        env.step(u.expert_action())
    timed, elapsed, cpu, episodes = 0, 0.0, 0.0, 0
    while timed < steps:
        t0, c0 = time.perf_counter(), time.process_time()
        _, _, term, trunc, _ = env.step(u.expert_action())
        elapsed += time.perf_counter() - t0
        cpu += time.process_time() - c0
        timed += 1
        if term or trunc:
            episodes += 1
            env.reset()
    print(
        f"Drive speed: {timed} steps in {elapsed:.2f} s = {timed / elapsed:.1f} steps/s "
        f"(six cameras {width} x {height}, oracle mapper, ego grid {u.config.ego_grid.shape}, "
        f"metrics and occupancy reward every step; {episodes} resets excluded)"
    )
    print(
        f"  CPU time of this process: {1000 * cpu / timed:.1f} ms a step = {timed / cpu:.1f} steps per CPU second "
        f"(wall-clock / CPU = {elapsed / cpu:.2f}: above 1 the step waited for a core)"
    )
    split = {
        "render + traffic + mapper update + ground truth": 0.0,
        "prediction on the ego grid + scores": 0.0,
    }
    n = 20
    for _ in range(n):
        t0 = time.perf_counter()
        u._observe()
        t1 = time.perf_counter()
        u._metrics()
        t2 = time.perf_counter()
        split["render + traffic + mapper update + ground truth"] += (t1 - t0) / n
        split["prediction on the ego grid + scores"] += (t2 - t1) / n
    renderers = list(u._renderers.values())
    t0 = time.perf_counter()
    for _ in range(n):
        for k, pose in enumerate(f.cam_to_world for f in u.frames):
            renderers[0 if k != 3 else -1].render(pose, modes=("rgb", "depth", "labels"))
    split["of which the six renders alone"] = (time.perf_counter() - t0) / n
    # The same six frames at 16 x 9 pixels: what the renders cost besides filling pixels.
    from gpocc_env.render.config import RenderConfig
    from gpocc_env.render.renderer import SceneRenderer

    tiny = {
        hfov: SceneRenderer(
            u._loaded.streets.scene,
            RenderConfig(width=16, height=9, hfov_deg=hfov, zfar=80.0, cull_tile_m=8.0),
        )
        for hfov in (70.0, 110.0)
    }
    for r in tiny.values():
        r.render(u.frames[0].cam_to_world, modes=("rgb", "depth", "labels"))
    t0 = time.perf_counter()
    for _ in range(n):
        for k, pose in enumerate(f.cam_to_world for f in u.frames):
            tiny[110.0 if k == 3 else 70.0].render(pose, modes=("rgb", "depth", "labels"))
    split["the same six renders at 16 x 9 px (no traffic)"] = (time.perf_counter() - t0) / n
    for r in tiny.values():
        r.close()
    print("  per step: " + ", ".join(f"{k} {1000 * v:.1f} ms" for k, v in split.items()))
    env.close()


def bench_scores(scenes: int, steps: int, width: int, height: int, ego_grid: str) -> None:
    print(f"\nScores on the first {scenes} val streets, {steps} steps each, every ego-grid voxel scored:")
    rows = {}
    for name, mapper, kwargs in (
        ("oracle", "oracle", {}),
        ("oracle + memory", "oracle", {"memory": True}),
        ("depth back-projection", "backprojection", {}),
    ):
        m = OccupancyMetrics(num_classes=OUTDOOR_NUM_CLASSES)
        for index in range(scenes):
            env = gym.make(
                "GPOcc/DriveLaneFollow-v0",
                split="val",
                scene_index=index,
                camera={"width": width, "height": height},
                mapper=mapper,
                mapper_kwargs=kwargs,
                ego_grid=ego_grid,
                info_metrics=False,
            )
            env.reset(seed=index)
            u = env.unwrapped
            if mapper == "oracle" and not kwargs:
                parts = u._loaded.streets.scene.parts
                print(
                    f"  {u._loaded.streets.name}: {len(parts)} meshes, {sum(len(p.mesh.faces) for p in parts)} "
                    f"triangles, {len(u._loaded.streets.traffic.actors)} moving actors"
                )
            for _ in range(steps):
                _, _, term, trunc, _ = env.step(u.expert_action())
                m.update(u.prediction(), u.ground_truth())
                if term or trunc:
                    break
            env.close()
        rows[name] = m
    names = OUTDOOR_CLASS_NAMES[1:]
    print("| mapper | IoU | mIoU | " + " | ".join(names) + " |")
    print("| --- | --- | --- | " + " | ".join("---" for _ in names) + " |")
    for mapper, m in rows.items():
        per = m.per_class_iou()
        cells = " | ".join("-" if np.isnan(v) else f"{100 * v:.1f}" for v in per)
        print(f"| {mapper} | {100 * m.iou():.2f} | {100 * m.miou():.2f} | {cells} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--width", type=int, default=176)
    p.add_argument("--height", type=int, default=96)
    p.add_argument("--eval-scenes", type=int, default=4)
    p.add_argument("--eval-steps", type=int, default=40)
    p.add_argument("--ego-grid", default="small", choices=["small", "surroundocc"])
    a = p.parse_args()
    bench_speed(a.steps, a.width, a.height, a.ego_grid)
    if a.eval_scenes > 0:
        bench_scores(a.eval_scenes, a.eval_steps, a.width, a.height, a.ego_grid)


if __name__ == "__main__":
    main()
