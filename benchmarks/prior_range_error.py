"""Benchmark: how far the geometry prior's range along each ray is from the rendered depth, on val.

For each checkpoint, the prior's 1/4-resolution range (the paper's ``d`` of ``x_surf = d * r``) is
compared with the rendered depth turned into range the way the depth loss sees it
(:func:`~perception.priors.sensor_depth.downsample_depth_to_range`: each 4 x 4 block's median
z-depth, converted to distance along the block's ray; blocks with no hit are left out).

Printed per checkpoint: the mean and median absolute range error (metres) and the share of cells
within 0.16 m (two voxels) over every ``--frame-stride``-th frame of the first ``--max-sequences``
sequences. The perception results (``benchmarks/results/perception.md``) quote it with the
defaults below.

Run: ``.venv/bin/python benchmarks/prior_range_error.py --data VAL_DIR CKPT [CKPT ...]``
"""

from __future__ import annotations

import argparse

import torch
from tqdm import tqdm

from perception.checkpoints import load_checkpoint
from perception.data import PriorFrameDataset
from perception.priors.base import GeometryPrior
from perception.priors.sensor_depth import downsample_depth_to_range

WITHIN_M = 0.16


def val_frames(data: str, max_sequences: int, frame_stride: int) -> dict[str, torch.Tensor]:
    """``images [N, 3, H, W]``, ``depth [N, H, W]`` z-depth (m), ``intrinsics [N, 3, 3]``, ``cam_to_world [N, 4, 4]``."""
    ds = PriorFrameDataset(data)
    sequences = ds.index.sequences[:max_sequences]
    chosen = [i for i, (s, f) in enumerate(ds.items) if s in sequences and f % frame_stride == 0]
    if not chosen:
        raise SystemExit(
            f"{data}: no frames with --max-sequences {max_sequences} --frame-stride {frame_stride}"
        )
    items = [ds[i] for i in chosen]
    return {k: torch.cat([it[k] for it in items]) for k in items[0]}


def predicted_ranges(prior: GeometryPrior, frames: dict[str, torch.Tensor], batch: int = 16) -> torch.Tensor:
    """``[N, 1, H/4, W/4]`` the prior's own range (metres, ``predicted_depth``) for every frame."""
    out = []
    with torch.inference_mode():
        for i in range(0, len(frames["images"]), batch):
            images, k = frames["images"][i : i + batch], frames["intrinsics"][i : i + batch]
            pose = {"cam_to_world": frames["cam_to_world"][i : i + batch]} if prior.uses_pose else {}
            # the prior's own prediction, the range the depth loss supervises
            out.append(prior(images, k, **pose).predicted_depth)
    return torch.cat(out)


def range_errors(checkpoint: str, frames: dict[str, torch.Tensor]) -> torch.Tensor:
    """``[M]`` absolute range errors (m) of the checkpoint's prior over every cell with a hit."""
    predicted = predicted_ranges(load_checkpoint(checkpoint).model.prior.eval(), frames)
    target, valid = downsample_depth_to_range(frames["depth"].float(), frames["intrinsics"].float())
    return (predicted - target).abs()[valid]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("checkpoints", nargs="+", help="model checkpoints (.pt) whose priors to compare")
    p.add_argument("--data", required=True, help="val data set folder (perception.data manifest)")
    p.add_argument("--max-sequences", type=int, default=8)
    p.add_argument("--frame-stride", type=int, default=4)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    frames = val_frames(args.data, args.max_sequences, args.frame_stride)
    print(f"{len(frames['images'])} frames of {args.data}")
    for path in tqdm(args.checkpoints, desc="checkpoints", leave=False):
        e = range_errors(path, frames)
        within = 100 * float((e < WITHIN_M).float().mean())
        tqdm.write(
            f"{path}: range error mean {float(e.mean()):.3f} m, median {float(e.median()):.3f} m, "
            f"within {WITHIN_M} m {within:.1f} %"
        )


if __name__ == "__main__":
    main()
