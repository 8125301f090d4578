"""Benchmark data: a copy of a data set whose rendered depth carries a fraction of a prior's error.

How good must an RGB prior's depth be for the occupancy to reach a given figure? The RGB-D model
reads the rendered depth; here that depth is replaced by

    z' = z * (1 + alpha * (d_prior / d_true - 1))

per 4 x 4 block (``d``: the range along the block's ray, as the depth loss and the sensor-depth
prior see it, :func:`~perception.priors.sensor_depth.downsample_depth_to_range`), so ``alpha = 1``
gives the RGB-D model the prior's own depth error (its structure: scale, shrunken rooms, smeared
edges) at the sensor's full resolution, and ``alpha = 0.5`` half of it, everywhere. Scoring the
RGB-D checkpoint on the copies with ``python -m perception.evaluation.cli`` traces the occupancy
against the depth error with the same heads and the same rule.

Everything but ``depth`` is copied unchanged; the manifest records where the copy came from
(``degraded_depth``). Printed: the mean and median range error of the copy against the original.

Run: ``.venv/bin/python benchmarks/degraded_depth.py --data VAL_DIR --prior-checkpoint CKPT --alpha 0.5 --out-dir OUT``
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from perception.checkpoints import load_checkpoint
from perception.data.datasets import rgbd_to_tensors
from perception.data.shards import read_manifest, read_sequence, write_manifest, write_shard
from perception.priors.base import GeometryPrior
from perception.priors.sensor_depth import downsample_depth_to_range


def degrade_depth(
    prior: GeometryPrior,
    arrays: dict[str, np.ndarray],  # one decoded sequence (rgb [T, H, W, 3], depth [T, H, W], ...)
    alpha: float,
    batch: int = 16,
) -> np.ndarray:  # -> [T, H, W] float32 z-depth, metres, 0 where the original has no hit
    """The sequence's z-depth moved ``alpha`` of the way to the prior's prediction (per 4 x 4 block)."""
    t_all = arrays["depth"].shape[0]
    out = []
    with torch.inference_mode():
        for i in range(0, t_all, batch):
            item = rgbd_to_tensors(arrays, slice(i, i + batch))
            images, depth, k = item["images"], item["depth"].float(), item["intrinsics"].float()
            pose = (
                {"cam_to_world": torch.from_numpy(arrays["cam_to_world"][i : i + batch].copy())}
                if prior.uses_pose
                else {}
            )
            predicted = prior(images, k, **pose).predicted_depth  # [b, 1, H/4, W/4] range, metres
            target, valid = downsample_depth_to_range(depth, k)  # [b, 1, H/4, W/4]
            ratio = torch.where(valid, predicted / target.clamp_min(1e-6), torch.ones_like(target))
            ratio_full = F.interpolate(ratio, scale_factor=4, mode="nearest")[:, 0]  # [b, H, W]
            # z and the range along the same ray scale together, so the ratio carries over to z.
            moved = depth * (1.0 + alpha * (ratio_full - 1.0))
            out.append(torch.where(depth > 0, moved, depth).numpy().astype(np.float32))
    return np.concatenate(out)


def range_error(original: np.ndarray, degraded: np.ndarray, intrinsics: np.ndarray) -> np.ndarray:
    """``[M]`` absolute range errors (m) of ``degraded`` against ``original`` over the blocks with a hit."""
    k = torch.from_numpy(intrinsics).float()
    a, valid = downsample_depth_to_range(torch.from_numpy(original).float(), k)
    b, _ = downsample_depth_to_range(torch.from_numpy(degraded).float(), k)
    return (a - b).abs()[valid].numpy()


def build(data: str, prior_checkpoint: str, alpha: float, out_dir: str) -> np.ndarray:
    """Write the degraded copy of ``data`` to ``out_dir``; returns the range errors of the copy."""
    if not 0.0 <= alpha <= 1.0:
        raise SystemExit(f"--alpha must be in [0, 1] (the fraction of the prior's error), got {alpha}")
    src, dst = Path(data), Path(out_dir)
    if src.resolve() == dst.resolve():
        raise SystemExit(f"--out-dir {out_dir} is the source data set; choose a new folder")
    manifest = read_manifest(src)
    prior = load_checkpoint(prior_checkpoint).model.prior.eval()
    new = copy.deepcopy(manifest)  # written only once every shard is, so it is complete as copied
    errors = []
    for entry in tqdm(new["shards"], desc=f"degrading {src.name} (alpha {alpha})"):
        sequences = {}
        for s in entry["sequences"]:
            arrays = read_sequence(src / entry["file"], s)
            degraded = degrade_depth(prior, arrays, alpha)
            errors.append(range_error(arrays["depth"], degraded, arrays["intrinsics"]))
            sequences[s] = {**arrays, "depth": degraded}
        entry["sha256"] = write_shard(dst / entry["file"], sequences)
    new["degraded_depth"] = {
        "source": str(src.resolve()),
        "prior_checkpoint": str(Path(prior_checkpoint).resolve()),
        "alpha": alpha,
    }
    write_manifest(dst, new)
    return np.concatenate(errors)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", required=True, help="data set folder to copy (perception.data manifest)")
    p.add_argument("--prior-checkpoint", required=True, help="checkpoint whose prior's depth error is used")
    p.add_argument("--alpha", type=float, required=True, help="fraction of the prior's error, in [0, 1]")
    p.add_argument("--out-dir", required=True, help="new data set folder")
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    e = build(args.data, args.prior_checkpoint, args.alpha, args.out_dir)
    print(
        f"{args.out_dir}: alpha {args.alpha}, range error against {args.data}: mean {float(e.mean()):.3f} m, "
        f"median {float(np.median(e)):.3f} m"
    )


if __name__ == "__main__":
    main()
