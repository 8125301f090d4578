"""Benchmark: sparse Gaussian-to-occupancy against the dense reference and the scatter floor.

Setup: 6,000 Gaussians, scales uniform in 0.02..0.10 m, random rotations, means uniform
in the 60 x 60 x 36 local grid (0.08 m voxels, yawed), m = 3, float32, torch threads as is.

Figures printed:
- dense reference forward (estimated from a subset of Gaussians, scaled linearly: it is O(N V));
- sparse forward (no grad), forward with grad, forward + backward;
- scatter floor: one bare ``index_add_`` of all (Gaussian, voxel) pair contributions, the same
  pairs in the same order as the sparse op, with the 13 channels every implementation accumulates
  (log(1 - g), prior, 11 weighted semantics); the 1-channel floor is printed for information;
- ratios against the targets (dense / sparse >= 100, sparse / floor <= 3, fwd+bwd / fwd <= 4) and
  pairs per second.

Run: ``.venv/bin/python benchmarks/bench_splat.py [--gaussians 6000] [--repeats 5] [--threads N]``
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np
import torch

from gpocc_env.core.camera import pose_from_yaw_pitch
from gpocc_env.core.grid import local_grid_for_pose
from perception.gaussians import Gaussians, normalize
from perception.splatting import SplatConfig, gaussians_to_occupancy, gaussians_to_occupancy_dense
from perception.splatting.fields import NUM_FIELD_CHANNELS, TorchGrid
from perception.splatting.splat import _chunk_index, _quadratic_features, build_plan


def timed(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``fn`` over ``repeats`` runs after one warm-up, seconds."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def random_gaussians(n: int, grid, generator: torch.Generator) -> Gaussians:
    extent = torch.tensor(grid.extent, dtype=torch.float64)
    local = torch.rand(n, 3, generator=generator, dtype=torch.float64) * extent
    means = local @ torch.tensor(grid.rotation).T + torch.tensor(grid.origin)
    return Gaussians(
        means=means.float(),
        scales=0.02 + 0.08 * torch.rand(n, 3, generator=generator),
        rotations=normalize(torch.randn(n, 4, generator=generator)),
        opacities=torch.rand(n, generator=generator),
        semantics=torch.randn(n, 11, generator=generator),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--gaussians", type=int, default=6000)
    parser.add_argument(
        "--dense-subset", type=int, default=150, help="Gaussians timed by the dense reference"
    )
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--max-pairs", type=int, default=SplatConfig().max_pairs_per_chunk)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: leave as is)")
    args = parser.parse_args()
    if args.threads > 0:
        torch.set_num_threads(args.threads)

    gen = torch.Generator().manual_seed(0)
    pose = pose_from_yaw_pitch(np.array([1.0, 2.0, 1.4]), yaw=0.4)  # a yawed local grid
    grid = local_grid_for_pose(pose, floor_z=0.0)
    config = SplatConfig(radius_sigmas=3.0, max_pairs_per_chunk=args.max_pairs)
    g = random_gaussians(args.gaussians, grid, gen)

    tg = TorchGrid.from_spec(grid, g.device, g.dtype)
    u, _ = _quadratic_features(g, tg)
    plan = build_plan(g, u, grid, config)
    pairs = plan.num_pairs
    index = torch.cat([_chunk_index(plan, c).reshape(-1) for c in plan.chunks])
    values13 = torch.rand(pairs, NUM_FIELD_CHANNELS, generator=gen)
    values1 = torch.rand(pairs, generator=gen)
    V = grid.num_voxels

    def floor13() -> None:
        torch.zeros(V + 1, NUM_FIELD_CHANNELS).index_add_(0, index, values13)

    def floor1() -> None:
        torch.zeros(V + 1).index_add_(0, index, values1)

    def sparse_fwd() -> None:
        with torch.no_grad():
            gaussians_to_occupancy(g, grid, config)

    leaves = [
        t.clone().requires_grad_(True) for t in (g.means, g.scales, g.rotations, g.opacities, g.semantics)
    ]
    gl = Gaussians(*leaves)
    weight = torch.rand(*grid.shape, 12, generator=gen)

    def sparse_fwd_grad() -> torch.Tensor:
        return gaussians_to_occupancy(gl, grid, config)

    def sparse_fwd_bwd() -> None:
        (sparse_fwd_grad() * weight).sum().backward()

    sub = g[torch.arange(args.dense_subset)]

    def dense_subset() -> None:
        with torch.no_grad():
            gaussians_to_occupancy_dense(sub, grid, config)

    print(
        f"grid {grid.shape}, voxel {grid.voxel_size} m, {args.gaussians} Gaussians, m = {config.radius_sigmas}"
    )
    print(
        f"torch {torch.__version__}, threads {torch.get_num_threads()}, pairs {pairs:,} "
        f"({pairs / max(1, len(g)):.0f} per Gaussian, {len(plan.chunks)} chunks)"
    )
    t_floor13 = timed(floor13, args.repeats)
    t_floor1 = timed(floor1, args.repeats)
    t_fwd = timed(sparse_fwd, args.repeats)
    t_fwd_grad = timed(sparse_fwd_grad, args.repeats)
    t_fwd_bwd = timed(sparse_fwd_bwd, args.repeats)
    t_dense = timed(dense_subset, max(1, args.repeats // 2)) * args.gaussians / args.dense_subset

    print(
        f"dense reference fwd (est. from {args.dense_subset} Gaussians x {args.gaussians / args.dense_subset:.0f})"
        f": {t_dense * 1e3:10.1f} ms"
    )
    print(f"sparse fwd (no grad)          : {t_fwd * 1e3:10.1f} ms   {pairs / t_fwd / 1e6:7.1f} M pairs/s")
    print(f"sparse fwd (grad enabled)     : {t_fwd_grad * 1e3:10.1f} ms")
    print(
        f"sparse fwd + bwd              : {t_fwd_bwd * 1e3:10.1f} ms   {pairs / t_fwd_bwd / 1e6:7.1f} M pairs/s"
    )
    print(f"scatter floor, 13 channels    : {t_floor13 * 1e3:10.1f} ms")
    print(f"scatter floor, 1 channel      : {t_floor1 * 1e3:10.1f} ms   (for information)")
    checks = [
        ("dense / sparse fwd", t_dense / t_fwd, ">= 100", t_dense / t_fwd >= 100),
        ("sparse fwd / floor(13)", t_fwd / t_floor13, "<= 3", t_fwd / t_floor13 <= 3),
        ("fwd+bwd / fwd(grad)", t_fwd_bwd / t_fwd_grad, "<= 4", t_fwd_bwd / t_fwd_grad <= 4),
    ]
    for name, ratio, target, ok in checks:
        print(f"{name:24s}: {ratio:8.2f}   target {target:6s} {'MET' if ok else 'MISSED'}")


if __name__ == "__main__":
    main()
