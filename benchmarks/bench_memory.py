"""Benchmark: the incremental Gaussian memory over 300 frames circling one room, both modes.

Frames are synthesised: surface points of a box room (floor, ceiling, walls, a window, furniture
boxes) visible from each pose (90 x 70 degree view, 0.2..4.8 m, no occlusion), subsampled to a few
thousand per frame like the model's output after pruning, with 1 cm noise, flat Gaussians along the
surface, random opacities and logits peaked at the surface's class. The camera circles the room
twice (150 frames a lap), so the second lap revisits what the first saw.

Printed: memory size and per-frame update time (that frame, and the mean of the 10 frames ending
there) at frames 30, 100 and 300 for the "paper" and "bounded" modes, and the occupancy IoU of each
final memory against the voxels holding the surface points any frame saw.

Run: ``.venv/bin/python benchmarks/bench_memory.py [--frames 300] [--per-frame 3000] [--threads N]``
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import torch
from tqdm import tqdm

from gpocc_env.core.grid import VoxelGridSpec
from perception.gaussians import Gaussians, rotmat_to_quat
from perception.memory import GaussianMemory, MemoryConfig

ROOM = np.array([6.0, 5.0, 2.8])
# (min corner, max corner, class id) of furniture boxes; classes as docs/architecture.md
FURNITURE = [
    ((0.5, 0.5, 0.0), (2.5, 2.0, 0.5), 6),  # bed
    ((4.0, 0.4, 0.0), (5.2, 1.2, 0.75), 8),  # table
    ((3.5, 3.8, 0.0), (5.5, 4.7, 0.8), 7),  # sofa
    ((0.3, 3.5, 0.0), (1.0, 4.7, 1.9), 10),  # wardrobe
    ((4.2, 1.4, 0.0), (4.7, 1.9, 0.9), 5),  # chair
]


def sample_box_faces(lo, hi, density: float, rng: np.random.Generator, inward: bool):
    """Points, normals on the 6 faces of a box (inward normals for the room's own walls)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    pts, nrm = [], []
    for axis in range(3):
        for side, value in ((-1, lo[axis]), (1, hi[axis])):
            others = [a for a in range(3) if a != axis]
            area = np.prod(hi[others] - lo[others])
            n = rng.poisson(area * density)
            p = rng.uniform(lo, hi, size=(n, 3))
            p[:, axis] = value
            normal = np.zeros(3)
            normal[axis] = -side if inward else side
            pts.append(p)
            nrm.append(np.broadcast_to(normal, (n, 3)))
    return np.concatenate(pts), np.concatenate(nrm)


def build_room(rng: np.random.Generator, density: float = 1000.0):
    """``(points [P, 3], normals [P, 3], classes [P])`` of the room's surfaces."""
    p, n = sample_box_faces((0, 0, 0), ROOM, density, rng, inward=True)
    cls = np.full(len(p), 3)  # wall
    cls[np.isclose(p[:, 2], 0.0)] = 2  # floor
    cls[np.isclose(p[:, 2], ROOM[2])] = 1  # ceiling
    window = np.isclose(p[:, 0], ROOM[0]) & (np.abs(p[:, 1] - 2.5) < 0.8) & (np.abs(p[:, 2] - 1.5) < 0.6)
    cls[window] = 4
    pts, nrms, classes = [p], [n], [cls]
    for lo, hi, c in FURNITURE:
        fp, fn = sample_box_faces(lo, hi, density, rng, inward=False)
        keep = fp[:, 2] > 1e-6  # the bottom face touches the floor: not visible
        pts.append(fp[keep])
        nrms.append(fn[keep])
        classes.append(np.full(int(keep.sum()), c))
    return np.concatenate(pts), np.concatenate(nrms), np.concatenate(classes)


def frame_gaussians(
    points, normals, classes, t: int, frames_per_lap: int, per_frame: int, rng
) -> tuple[Gaussians, np.ndarray]:
    """World-frame Gaussians a camera at step ``t`` of the circle would predict, and the visible
    surface points (``[P]`` bool) they were drawn from."""
    angle = 2 * math.pi * t / frames_per_lap
    cam = np.array([3.0 + 1.2 * math.cos(angle), 2.5 + 1.2 * math.sin(angle), 1.4])
    yaw = angle + 0.4 * math.sin(3 * angle)  # looking outwards, sweeping a little
    fwd = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    d = points - cam
    dist = np.linalg.norm(d, axis=1)
    horiz = np.degrees(np.arctan2(d[:, 1], d[:, 0]) - yaw)
    horiz = (horiz + 180) % 360 - 180
    vert = np.degrees(np.arctan2(d[:, 2], np.maximum(d @ fwd, 1e-6)))
    visible = (np.abs(horiz) < 45) & (np.abs(vert) < 35) & (dist > 0.2) & (dist < 4.8) & (d @ fwd > 0)
    idx = np.flatnonzero(visible)
    visible_idx = idx
    idx = rng.choice(idx, size=min(per_frame, len(idx)), replace=False)
    n = len(idx)
    normal = normals[idx]
    # a frame with the surface normal as the third axis: flat Gaussians lying on the surface
    helper = np.where(np.abs(normal[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0.0, 1, 0]]))
    t1 = np.cross(normal, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(normal, t1)
    R = np.stack([t1, t2, normal], axis=-1)
    scales = np.concatenate([rng.uniform(0.03, 0.07, (n, 2)), rng.uniform(0.02, 0.04, (n, 1))], axis=1)
    logits = rng.normal(0.0, 1.0, (n, 11))
    logits[np.arange(n), classes[idx] - 1] += 4.0
    seen = np.zeros(len(points), dtype=bool)
    seen[visible_idx] = True
    g = Gaussians(
        means=torch.tensor(points[idx] + rng.normal(0, 0.01, (n, 3)), dtype=torch.float32),
        scales=torch.tensor(scales, dtype=torch.float32),
        rotations=rotmat_to_quat(torch.tensor(R, dtype=torch.float32)),
        opacities=torch.tensor(rng.uniform(0.3, 1.0, n), dtype=torch.float32),
        semantics=torch.tensor(logits, dtype=torch.float32),
    )
    return g, seen


def occupancy_iou(memory: GaussianMemory, points: np.ndarray) -> float:
    """IoU of the memory's occupied voxels (P(occupied) > 0.5) with the voxels holding the observed
    surface points ``points``, over the room's scene grid."""
    grid = VoxelGridSpec.around_bounds(np.stack([np.zeros(3), ROOM]), 0.08)
    idx, inside = grid.world_to_index(points)
    gt = np.zeros(grid.shape, dtype=bool)
    gt[tuple(idx[inside].T)] = True
    pred = (1.0 - memory.occupancy(grid)[..., 0]).numpy() > 0.5
    return float((gt & pred).sum() / max(1, (gt | pred).sum()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--per-frame", type=int, default=3000)
    parser.add_argument("--frames-per-lap", type=int, default=150)
    parser.add_argument("--no-iou", action="store_true", help="skip the final occupancy IoU")
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: leave as is)")
    args = parser.parse_args()
    if args.threads > 0:
        torch.set_num_threads(args.threads)

    points, normals, classes = build_room(np.random.default_rng(0))
    marks = [m for m in (30, 100, 300) if m <= args.frames] or [args.frames]
    print(
        f"room {ROOM.tolist()} m, {len(points):,} surface points, {args.frames} frames, "
        f"~{args.per_frame} Gaussians a frame, torch threads {torch.get_num_threads()}"
    )
    results = {}
    for mode in ("paper", "bounded"):
        memory = GaussianMemory(MemoryConfig(mode=mode))
        rng = np.random.default_rng(1)  # the same frames for both modes
        sizes, times = [], []
        observed = np.zeros(len(points), dtype=bool)
        for t in tqdm(range(args.frames), desc=mode, leave=False):
            frame, seen = frame_gaussians(
                points, normals, classes, t, args.frames_per_lap, args.per_frame, rng
            )
            observed |= seen
            t0 = time.perf_counter()
            memory.update(frame)
            times.append(time.perf_counter() - t0)
            sizes.append(len(memory))
        iou = float("nan") if args.no_iou else occupancy_iou(memory, points[observed])
        results[mode] = (sizes, times, iou)

    print(f"\n{'mode':8s} {'frame':>6s} {'memory size':>12s} {'update ms':>10s} {'mean ms (10)':>13s}")
    for mode, (sizes, times, _) in results.items():
        for m in marks:
            window = times[max(0, m - 10) : m]
            print(
                f"{mode:8s} {m:6d} {sizes[m - 1]:12,d} {times[m - 1] * 1e3:10.1f} {np.mean(window) * 1e3:13.1f}"
            )
    for mode, (_, _, iou) in results.items():
        print(f"{mode:8s} final occupancy IoU vs observed surface voxels: {iou:.3f}")


if __name__ == "__main__":
    main()
