"""Benchmark: where an RGB prior's range error lies, and what three cheap fixes could recover of it.

``benchmarks/prior_range_error.py`` gives one mean per checkpoint. This script splits it, on the
same cells (every ``--frame-stride``-th frame of the first ``--max-sequences`` sequences; each
4 x 4 block's median range, :func:`~perception.priors.sensor_depth.downsample_depth_to_range`):

- **by the block's surface**: *edge* blocks hold a depth step (their rendered z-depth spans more
  than ``--edge-spread`` of their nearest depth, or they have holes), *near-edge* blocks touch an
  edge block, *planar* ones are the rest. An error in the planar blocks is the room's layout or
  scale, not a smeared boundary;
- **against a per-frame scale oracle**: the error left after each frame's prediction is scaled by
  its median ratio to the truth (an upper bound on what any global scale correction can do);
- **with mirror averaging** (test-time augmentation): the mean of the prediction and the mirrored
  frame's prediction mirrored back (``perception.training.steps.mirror_frames``);

and, once per data set (no checkpoint needed), the **floor-contact ceiling**: the world has z up
and the floor at z = 0 (``docs/architecture.md``), so a cell that shows the floor has an exact
horizontal distance from the pose alone, and a vertical surface has the horizontal distance of
the floor where it stands. Printed is the share of the non-floor cells whose true horizontal
distance some visible floor cell below them in the same column matches within ``--contact-m``
(and the nearest such floor cell, the surface's foot when it is visible), an upper bound on what
a network that copies the floor distance of a wall's foot up the column could make exact.

Run: ``.venv/bin/python benchmarks/prior_error_anatomy.py --data VAL_DIR [CKPT ...]``
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

import torch
import torch.nn.functional as F
from tqdm import tqdm

from perception.checkpoints import load_checkpoint
from perception.priors.mono_depth import floor_distance, horizontal_norm, ray_up
from perception.priors.rays import camera_rays, scale_intrinsics
from perception.priors.sensor_depth import downsample_depth_to_range
from perception.training.steps import mirror_frames

_spec = importlib.util.spec_from_file_location(
    "prior_range_error", Path(__file__).resolve().parent / "prior_range_error.py"
)
prior_range_error = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(prior_range_error)

BLOCK = 4  # the prior's grid is 1/4 of the image (downsample_depth_to_range)
_FLOOR_TOLERANCE = 0.03  # a cell is floor when its horizontal distance is within 3 % of the floor plane's


def edge_blocks(
    depth: torch.Tensor, spread: float
) -> torch.Tensor:  # [N, H, W] z-depth, 0 = no hit -> [N, H/4, W/4]
    """Blocks with a depth step: their depth spans more than ``spread`` of the nearest, or a hole."""
    d = depth.unsqueeze(1)
    hit = d > 0
    far = F.max_pool2d(d, BLOCK)
    near = -F.max_pool2d(torch.where(hit, -d, torch.full_like(d, -1e9)), BLOCK)
    holes = F.max_pool2d((~hit).float(), BLOCK) > 0
    return ((far - near > spread * near) | holes)[:, 0]


def floor_distance_grid(
    intrinsics: torch.Tensor,  # [N, 3, 3] pixels, full resolution
    cam_to_world: torch.Tensor,  # [N, 4, 4] OpenCV camera to world (z up, floor at z = 0)
    full_height: int,
    h: int,
    w: int,
) -> tuple[
    torch.Tensor, torch.Tensor
]:  # -> ([N, h, w] metres, inf above the horizon; [N, h, w] sqrt(1 - u^2))
    """The horizontal distance at which each cell's ray meets the floor, and the ray's horizontal part."""
    rays = camera_rays(scale_intrinsics(intrinsics.float(), h / full_height), h, w)  # [N, h, w, 3] camera
    up = ray_up(rays, cam_to_world.float())
    return floor_distance(up, cam_to_world[:, 2, 3].float())[0], horizontal_norm(up)


def floor_contact_error(
    rho: torch.Tensor,  # [N, h, w] true horizontal distance, metres
    floor: torch.Tensor,  # [N, h, w] horizontal distance of the floor along each cell's ray
    is_floor: torch.Tensor,  # [N, h, w] bool, the cell shows the floor
) -> tuple[
    torch.Tensor, torch.Tensor
]:  # -> ([N, h, w] nearest contact's error, [N, h, w] best contact's error)
    """Error of the floor distance of the floor cells below each cell in its column (inf: none below).

    The first is the nearest floor cell at or below the cell's row (a wall's foot when it is
    visible), the second the best of them all.
    """
    h = rho.shape[1]
    inf = torch.full_like(rho, float("inf"))
    nearest, best = inf.clone(), inf.clone()
    below = torch.full_like(rho[:, 0], float("nan"))  # [N, w] the nearest floor cell's distance so far
    for row in range(h - 1, -1, -1):  # bottom up
        below = torch.where(is_floor[:, row], floor[:, row], below)
        nearest[:, row] = (below - rho[:, row]).abs().nan_to_num(nan=float("inf"))
    rows = torch.arange(h, device=rho.device).view(1, h, 1)
    for row in range(h):  # a floor cell in this row serves every cell at or above it in its column
        usable = is_floor[:, row : row + 1] & (rows <= row)  # [N, h, w]
        best = torch.minimum(best, torch.where(usable, (floor[:, row : row + 1] - rho).abs(), inf))
    return nearest, best


def scale_oracle_error(
    predicted: torch.Tensor,  # [N, h, w] metres
    target: torch.Tensor,  # [N, h, w] metres
    valid: torch.Tensor,  # [N, h, w] bool
) -> torch.Tensor:  # -> [M] absolute errors after each frame's median-ratio scaling
    """The error left when each frame's prediction is scaled by its median ratio to the truth."""
    errors = []
    for p, t, v in zip(predicted, target, valid, strict=True):
        if v.any():
            scale = (t[v] / p[v]).median()
            errors.append((p[v] * scale - t[v]).abs())
    return torch.cat(errors)


def predict(checkpoint: str, frames: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """The prior's range ``[N, h, w]`` and its mirror-averaged range ``[N, h, w]`` (metres)."""
    prior = load_checkpoint(checkpoint).model.prior.eval()
    sequences = {k: v.unsqueeze(1) for k, v in frames.items()}  # [N, 1, ...]: mirror_frames' layout
    mirrored = mirror_frames(sequences, torch.ones(len(frames["images"]), dtype=torch.bool))
    plain = prior_range_error.predicted_ranges(prior, frames)[:, 0]
    flipped = prior_range_error.predicted_ranges(prior, {k: v[:, 0] for k, v in mirrored.items()})[:, 0]
    return plain, 0.5 * (plain + flipped.flip(-1))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("checkpoints", nargs="*", help="model checkpoints (.pt) whose priors to split")
    p.add_argument("--data", required=True, help="data set folder (perception.data manifest)")
    p.add_argument("--max-sequences", type=int, default=8)
    p.add_argument("--frame-stride", type=int, default=4)
    p.add_argument("--edge-spread", type=float, default=0.1, help="relative depth span of an edge block")
    p.add_argument("--contact-m", type=float, default=0.1, help="floor-contact match, metres")
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    frames = prior_range_error.val_frames(args.data, args.max_sequences, args.frame_stride)
    depth = frames["depth"].float()
    target, valid = downsample_depth_to_range(depth, frames["intrinsics"].float())
    target, valid = target[:, 0], valid[:, 0]
    edge = edge_blocks(depth, args.edge_spread)
    near_edge = (F.max_pool2d(edge.float().unsqueeze(1), 3, 1, 1)[:, 0] > 0) & ~edge
    groups = {"edge": valid & edge, "near-edge": valid & near_edge, "planar": valid & ~edge & ~near_edge}
    floor, horizontal = floor_distance_grid(
        frames["intrinsics"], frames["cam_to_world"], depth.shape[-2], *target.shape[-2:]
    )
    rho = target * horizontal
    is_floor = valid & ((rho - floor).abs() < _FLOOR_TOLERANCE * floor.clamp(min=0.5))
    nearest, best = floor_contact_error(rho, floor, is_floor)
    other = valid & ~is_floor
    share = {k: 100 * float(m.sum() / valid.sum()) for k, m in groups.items()}
    print(
        f"{len(depth)} frames of {args.data}: {int(valid.sum())} cells, floor {100 * float(is_floor.sum() / valid.sum()):.1f} %, "
        + ", ".join(f"{k} {s:.0f} %" for k, s in share.items())
    )
    print(
        f"floor-contact ceiling (non-floor cells within {args.contact_m} m): nearest floor below "
        f"{100 * float((nearest[other] < args.contact_m).float().mean()):.1f} %, best floor below "
        f"{100 * float((best[other] < args.contact_m).float().mean()):.1f} %"
    )
    for path in tqdm(args.checkpoints, desc="checkpoints", leave=False):
        predicted, averaged = predict(path, frames)
        e = (predicted - target).abs()
        parts = ", ".join(f"{k} {float(e[m].mean()):.3f}" for k, m in groups.items())
        tqdm.write(
            f"{path}: mean {float(e[valid].mean()):.3f} m ({parts}); per-frame scale oracle "
            f"{float(scale_oracle_error(predicted, target, valid).mean()):.3f} m; mirror-averaged "
            f"{float((averaged - target).abs()[valid].mean()):.3f} m; floor cells {float(e[is_floor].mean()):.3f} m"
        )


if __name__ == "__main__":
    main()
