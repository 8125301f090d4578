"""Benchmark: how well a checkpoint's Gaussians classify what their rays see, in 2D (no splat, no map).

Each 1/4-resolution ray's class is the argmax of its K Gaussians' mean class logits
(``GPOccModel.semantic_and_depth``, fusion over the frame itself); its target is the most frequent
class 1..11 of the ray's 4 x 4 block of the rendered class image
(:func:`~perception.losses.pixel_semantics.block_classes`, the semantic stage's target; blocks that
see no class are left out). Printed per checkpoint: the block accuracy, the IoU and recall of each
class and their mean ("pixel mIoU"), over every ``--frame-stride``-th frame of the data set (with
30-frame sequences and a stride that divides 30: the same frames of every sequence).

It separates the classes from the geometry: the voxel mIoU of the protocols also depends on where
the Gaussians lie and how the map fuses them (``benchmarks/results/perception.md``, "Sixteenth
session", quotes both).

Run: ``.venv/bin/python benchmarks/pixel_class_iou.py --data VAL_DIR CKPT [CKPT ...]``
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from tqdm import tqdm

from gpocc_env.core.classes import CLASS_NAMES, NUM_CLASSES
from gpocc_env.metrics.occupancy import OccupancyMetrics
from perception.checkpoints import load_checkpoint
from perception.data import FrameDataset
from perception.losses.focal import IGNORE_INDEX
from perception.losses.pixel_semantics import block_classes


def block_confusion(checkpoint: str, data: str, frame_stride: int) -> OccupancyMetrics:
    """The (target class, predicted class) counts over the chosen frames' 4 x 4 blocks."""
    model = load_checkpoint(checkpoint).model.eval()
    ds = FrameDataset(data)
    metrics = OccupancyMetrics(NUM_CLASSES, ignore_index=IGNORE_INDEX)  # blocks that see no class
    with torch.inference_mode():
        for i in tqdm(range(0, len(ds), frame_stride), desc=checkpoint, leave=False):
            item = {k: v.unsqueeze(0) for k, v in ds[i].items() if k != "local_grid_to_world"}
            logits, _ = model.semantic_and_depth(
                item["images"], item["intrinsics"], item["cam_to_world"], item["depth"]
            )  # [1, 1, h, w, K, C-1]
            pred = logits[0, 0].mean(dim=-2).argmax(dim=-1) + 1  # [h, w] class ids 1..C-1
            target = block_classes(item["labels"][0], NUM_CLASSES)[0]  # [h, w]
            metrics.update(pred.numpy(), target.numpy())
    return metrics


def class_scores(metrics: OccupancyMetrics) -> tuple[float, np.ndarray, np.ndarray]:
    """Block accuracy, per-class IoU and recall (classes 1..C-1, in %; 0 for a class never seen)."""
    tp, total = metrics.tp, metrics.confusion.sum()
    recall = np.divide(tp, tp + metrics.fn, out=np.zeros(len(tp)), where=tp + metrics.fn > 0)
    iou = np.nan_to_num(metrics.per_class_iou())
    return 100 * float(tp.sum() / max(total, 1)), 100 * iou, 100 * recall[1:]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("checkpoints", nargs="+", help="model checkpoints (.pt)")
    p.add_argument("--data", required=True, help="data set folder (perception.data manifest)")
    p.add_argument("--frame-stride", type=int, default=6)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    if args.frame_stride < 1:
        p.error(f"--frame-stride must be >= 1, got {args.frame_stride}")
    torch.set_num_threads(args.threads)
    for path in args.checkpoints:
        metrics = block_confusion(path, args.data, args.frame_stride)
        accuracy, iou, recall = class_scores(metrics)
        blocks = metrics.confusion.sum(axis=1)[1:]
        rows = "; ".join(
            f"{name} {i:.1f} (recall {r:.1f}, {int(n)} blocks)"
            for name, i, r, n in zip(
                CLASS_NAMES[1:], iou.tolist(), recall.tolist(), blocks.tolist(), strict=True
            )
        )
        print(f"{path} on {args.data}: pixel mIoU {float(iou.mean()):.2f}, block accuracy {accuracy:.1f} %")
        print(f"  per class IoU: {rows}")


if __name__ == "__main__":
    main()
