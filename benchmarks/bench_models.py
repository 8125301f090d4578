"""Frames per second of the GPOcc presets on this machine's CPU.

Prints, for each preset at 128 x 128 (built-in prior, randomly initialised weights):

- parameter counts per component;
- single-frame forward time (model only: prior, fusion, anchors, heads, pruning) and, with
  ``--splat``, the same plus splatting on the 60 x 60 x 36 local grid;
- ``gpocc_pp`` streaming over ``--frames`` frames with the key/value cache: mean time per frame
  around frames 10, 50 and 100 (flat thanks to the bounded cache) and overall frames per second.

Wall-clock times (``time.perf_counter``) are the figures; the process CPU time per frame
(``time.process_time``) is printed next to them because on a shared machine it is the steadier
estimate of the work (with ``--threads 1`` it equals the wall time of a quiet machine).

Target: ``gpocc_pp`` streaming with the built-in prior >= 10 frames/s.

Usage::

    .venv/bin/python benchmarks/bench_models.py [--size 128] [--frames 100] [--splat] [--threads N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from gpocc_env.core.camera import CameraIntrinsics, pose_from_yaw_pitch
from gpocc_env.core.grid import local_grid_for_pose
from perception.models import PRESETS, GPOccModel, preset


def _frame(
    size: int, i: int, gen: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, np.ndarray]:
    images = torch.rand(1, 1, 3, size, size, generator=gen)
    K = torch.tensor(CameraIntrinsics.from_hfov(90.0, size, size).matrix, dtype=torch.float32).expand(
        1, 1, 3, 3
    )
    pose = pose_from_yaw_pitch(np.array([0.05 * i, 0.0, 1.3]), yaw=0.05 * i, pitch=-0.2)
    return images, K, torch.tensor(pose, dtype=torch.float32).expand(1, 1, 4, 4), pose


def bench_single_frame(name: str, size: int, repeats: int, splat: bool) -> tuple[float, float, float | None]:
    """Mean wall and CPU seconds per single-frame forward (model only), and wall with local-grid splatting."""
    torch.manual_seed(0)
    model = GPOccModel(preset(name)).eval()
    gen = torch.Generator().manual_seed(0)
    images, K, c2w, pose = _frame(size, 0, gen)
    grids = [[local_grid_for_pose(pose, floor_z=0.0)]]
    with torch.inference_mode():
        for _ in range(3):
            model(images, K, c2w)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(repeats):
            model(images, K, c2w)
        model_only = (time.perf_counter() - t0) / repeats
        model_cpu = (time.process_time() - c0) / repeats
        with_splat = None
        if splat:
            model(images, K, c2w, local_grids=grids)
            t0 = time.perf_counter()
            for _ in range(max(2, repeats // 4)):
                model(images, K, c2w, local_grids=grids)
            with_splat = (time.perf_counter() - t0) / max(2, repeats // 4)
    return model_only, model_cpu, with_splat


def bench_streaming(name: str, size: int, frames: int) -> tuple[list[float], list[float]]:
    """Wall and CPU seconds per ``stream_step`` for each of ``frames`` frames."""
    torch.manual_seed(0)
    model = GPOccModel(preset(name)).eval()
    gen = torch.Generator().manual_seed(1)
    inputs = [_frame(size, i, gen)[:3] for i in range(frames)]
    times, cpu = [], []
    with torch.inference_mode():
        model.reset_stream()
        for _ in range(3):  # warm-up, then a fresh stream
            model.stream_step(*inputs[0])
        model.reset_stream()
        for images, K, c2w in inputs:
            t0, c0 = time.perf_counter(), time.process_time()
            model.stream_step(images, K, c2w)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
    return times, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=128, help="square image size (pixels)")
    parser.add_argument("--frames", type=int, default=100, help="frames of the streaming run")
    parser.add_argument("--repeats", type=int, default=20, help="timed single-frame forwards per preset")
    parser.add_argument(
        "--splat", action="store_true", help="also time forward + splatting on the local grid"
    )
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0 = torch's default)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, images {args.size} x {args.size}")

    print("\nparameter counts")
    for name in PRESETS:
        counts = GPOccModel(preset(name)).num_parameters()
        print(f"  {name:24s} " + ", ".join(f"{k} {v:,}" for k, v in counts.items()))

    print("\nsingle-frame forward (built-in prior)")
    for name in PRESETS:
        model_only, model_cpu, with_splat = bench_single_frame(name, args.size, args.repeats, args.splat)
        line = f"  {name:24s} {1000 * model_only:7.1f} ms  {1 / model_only:6.1f} frames/s  (CPU {1000 * model_cpu:6.1f} ms)"
        if with_splat is not None:
            line += f"   with splatting {1000 * with_splat:7.1f} ms  {1 / with_splat:6.1f} frames/s"
        print(line)

    print(
        f"\ngpocc_pp streaming over {args.frames} frames (key/value cache, window {preset('gpocc_pp').cache_window})"
    )
    wall, cpu = (np.asarray(x) for x in bench_streaming("gpocc_pp", args.size, args.frames))
    for f in (10, 50, 100):
        if f <= len(wall):
            sl = slice(max(0, f - 5), f)
            print(
                f"  frame {f:4d}: {1000 * wall[f - 1]:7.1f} ms; mean of frames {max(1, f - 4)}-{f}: "
                f"{1000 * wall[sl].mean():.1f} ms (CPU {1000 * cpu[sl].mean():.1f} ms)"
            )
    print(
        f"  overall: {len(wall) / wall.sum():.1f} frames/s (target >= 10), median {1000 * np.median(wall):.1f} ms, "
        f"CPU {1000 * cpu.mean():.1f} ms per frame"
    )


if __name__ == "__main__":
    main()
