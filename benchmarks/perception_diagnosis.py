"""Where a learned mapper loses: per-class IoU, confusion, false positives by distance, depth error, opacity.

For each checkpoint, on a data set (val, the foreign scenes, ...):

- **Embodied protocol** (by default the checkpoint's own mapper rule, as the evaluation scores it;
  ``--rule argmax``: the paper's argmax over all 16 anchors): per-class
  IoU, the confusion matrix over the observed voxels (rows: ground truth, columns: prediction), and
  the false positives binned by their distance to the nearest truly occupied voxel (Euclidean
  distance transform of the scene's ground truth, in voxels of 0.08 m).
- **Monocular protocol** (every ``--frame-stride``-th frame): per-class IoU and confusion on the
  frustum voxels of the local grid.
- **The prior's depth** on the same frames: the range the prior predicts (before any sensor depth
  replaces it) against the rendered range, median of each 4 x 4 block (the depth loss's target),
  as mean absolute error and bias per band of true range.
- **Opacity of true and false Gaussians** (unpruned, same frames): a Gaussian is *true* when its
  mean lies in an occupied ground-truth voxel of the local grid and *false* when it lies in an
  empty one. Printed: opacity quantiles of each, the share below the paper's pruning threshold
  0.01, and, per predicted class, the share of the class's Gaussians that pruning would remove.

Usage::

    PYOPENGL_PLATFORM=egl OMP_NUM_THREADS=1 .venv/bin/python benchmarks/perception_diagnosis.py \\
        assets/checkpoints/gpocc_pp.pt assets/checkpoints/gpocc_pp_rgbd.pt \\
        --data /work/gpocc_data/val --max-sequences 8 --frame-stride 6 --out diag_val.json
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np
import torch
from scipy.ndimage import distance_transform_edt

from gpocc_env.core.classes import CLASS_NAMES, NUM_CLASSES
from gpocc_env.mappers.protocol import occupancy_labels
from gpocc_env.metrics.occupancy import OccupancyMetrics
from perception.checkpoints import load_checkpoint
from perception.data.datasets import SequenceDataset
from perception.evaluation.methods import (
    ModelMethod,
    _frame_tensors,
    _sensor_depth,
    with_prune_tau,
)
from perception.evaluation.protocols import sequence_frames
from perception.mapping import GPOccMapperConfig
from perception.priors.sensor_depth import downsample_depth_to_range

logger = logging.getLogger("perception_diagnosis")

FP_BINS: tuple[tuple[float, float], ...] = (
    (0, 1.01),
    (1.01, 2.01),
    (2.01, 3.01),
    (3.01, 5.01),
    (5.01, 10.01),
    (10.01, 1e9),
)
FP_BIN_NAMES = ("<= 1", "(1, 2]", "(2, 3]", "(3, 5]", "(5, 10]", "> 10")
RANGE_BANDS: tuple[tuple[float, float], ...] = ((0, 1), (1, 2), (2, 3), (3, 4), (4, 6), (6, 100))
PRUNE_TAU = 0.01


def _fp_distances(pred: np.ndarray, gt: np.ndarray, scored: np.ndarray) -> np.ndarray:
    """Counts of false-positive voxels (predicted occupied, truly empty, scored) per :data:`FP_BINS`.

    Args:
        pred: ``[X, Y, Z]`` predicted class ids on the scene grid.
        gt: ``[X, Y, Z]`` ground-truth class ids (0 empty, 255 unknown).
        scored: ``[X, Y, Z]`` bool voxels the embodied protocol scores.
    """
    occupied = (gt > 0) & (gt != 255)
    dist = distance_transform_edt(~occupied)  # voxels to the nearest occupied one
    fp = scored & (pred > 0) & (gt == 0)
    d = dist[fp]
    return np.array(
        [int(((d > lo) & (d <= hi)).sum()) if lo > 0 else int((d <= hi).sum()) for lo, hi in FP_BINS]
    )


def _per_class(metrics: OccupancyMetrics) -> dict[str, object]:
    s = metrics.summary()
    tp, fp, fn = (int(v) for v in metrics.binary_counts())
    return {
        "iou": s["iou"],
        "miou": s["miou"],
        "per_class_iou": s["per_class"],
        "precision": tp / max(tp + fp, 1) * 100,
        "recall": tp / max(tp + fn, 1) * 100,
        "confusion": metrics.confusion.tolist(),
    }


def diagnose(
    path: str, data: SequenceDataset, max_sequences: int, stride: int, rule: str
) -> dict[str, object]:
    """Every figure of the module docstring for one checkpoint.

    ``rule``: ``"checkpoint"`` scores the embodied protocol with the checkpoint's ``mapper_defaults``
    (as the evaluation does by default), ``"argmax"`` with the paper's argmax and all 16 anchors.
    """
    loaded = load_checkpoint(path)
    model = loaded.model.eval()
    settings = dict(loaded.mapper_defaults) if rule == "checkpoint" else {}
    method = ModelMethod(Path(path).stem, model, mapper_config=GPOccMapperConfig.from_dict(settings))
    unpruned = with_prune_tau(model, 0.0)
    emb, mono = OccupancyMetrics(), OccupancyMetrics()
    fp_bins = np.zeros(len(FP_BINS), dtype=np.int64)
    err_sum = np.zeros(len(RANGE_BANDS))
    bias_sum = np.zeros(len(RANGE_BANDS))
    err_n = np.zeros(len(RANGE_BANDS), dtype=np.int64)
    op_true: list[np.ndarray] = []
    op_false: list[np.ndarray] = []
    cls_total = np.zeros(NUM_CLASSES, dtype=np.int64)
    cls_low = np.zeros(NUM_CLASSES, dtype=np.int64)
    n = min(max_sequences, len(data))
    t0 = time.perf_counter()
    for s in range(n):
        item = data[s]
        frames = sequence_frames(item)
        grid = item["scene_grid"]
        scored = item["observed"].any(axis=0)
        mapper = method.new_mapper()
        mapper.reset(grid)
        for f in frames:
            mapper.update([f.frame])
        pred = np.asarray(occupancy_labels(mapper, grid))
        mapper.close()
        gt = item["scene_labels"]
        emb.update(pred, gt, scored)
        fp_bins += _fp_distances(pred, gt, scored)
        for f in frames[::stride]:
            img, k, pose = _frame_tensors(f.frame, method.device)
            with torch.inference_mode():
                for m, name in ((model, "pruned"), (unpruned, "unpruned")):
                    m.reset_stream()
                    out = m(img, k, pose, _sensor_depth(m, f.frame, method.device), [[f.local_grid]])
                    if name == "pruned":
                        mono.update(
                            out.occupancy[0, 0].argmax(-1).to(torch.uint8).numpy(), f.local_labels, f.frustum
                        )
                        target, valid = downsample_depth_to_range(
                            torch.from_numpy(np.asarray(f.frame.depth, np.float32))[None], k[0], 4, "median"
                        )
                        pr = out.predicted_depth[0, 0].numpy()
                        tg, va = target[0, 0].numpy(), valid[0, 0].numpy()
                        for b, (lo, hi) in enumerate(RANGE_BANDS):
                            sel = va & (tg >= lo) & (tg < hi)
                            err_sum[b] += np.abs(pr[sel] - tg[sel]).sum()
                            bias_sum[b] += (pr[sel] - tg[sel]).sum()
                            err_n[b] += int(sel.sum())
                    else:
                        g = out.gaussians_world[0][0]
                        idx, inside = f.local_grid.world_to_index(g.means.numpy())
                        lab = np.full(len(idx), 255, dtype=np.int64)
                        lab[inside] = f.local_labels[idx[inside, 0], idx[inside, 1], idx[inside, 2]]
                        op = g.opacities.numpy()
                        op_true.append(op[(lab > 0) & (lab != 255)])
                        op_false.append(op[lab == 0])
                        cls = g.semantics.argmax(-1).numpy() + 1
                        cls_total += np.bincount(cls, minlength=NUM_CLASSES)
                        cls_low += np.bincount(cls[op < PRUNE_TAU], minlength=NUM_CLASSES)
        logger.info("%s: sequence %d / %d done (%.0f s)", Path(path).name, s + 1, n, time.perf_counter() - t0)
    ot, of = np.concatenate(op_true), np.concatenate(op_false)
    q = (0.05, 0.25, 0.5, 0.75, 0.95)
    return {
        "checkpoint": path,
        "embodied_mapper_settings": settings,
        "embodied": _per_class(emb),
        "monocular": _per_class(mono),
        "fp_by_distance_voxels": dict(zip(FP_BIN_NAMES, fp_bins.tolist(), strict=True)),
        "prior_range_error_m": {
            f"[{lo}, {hi})": {
                "mae": err_sum[b] / max(err_n[b], 1),
                "bias": bias_sum[b] / max(err_n[b], 1),
                "cells": int(err_n[b]),
            }
            for b, (lo, hi) in enumerate(RANGE_BANDS)
        },
        "opacity": {
            "true": {
                "count": len(ot),
                "quantiles": np.quantile(ot, q).tolist(),
                "below_tau": float((ot < PRUNE_TAU).mean()),
            },
            "false": {
                "count": len(of),
                "quantiles": np.quantile(of, q).tolist(),
                "below_tau": float((of < PRUNE_TAU).mean()),
            },
            "pruned_share_by_predicted_class": {
                CLASS_NAMES[c]: float(cls_low[c] / cls_total[c])
                for c in range(1, NUM_CLASSES)
                if cls_total[c] > 0
            },
        },
        "seconds": time.perf_counter() - t0,
    }


def _print(r: dict) -> None:
    names = [CLASS_NAMES[c] for c in range(1, NUM_CLASSES)]
    print(
        f"\n## {r['checkpoint']}  ({r['seconds']:.0f} s; embodied mapper settings {r['embodied_mapper_settings']})"
    )
    for proto in ("embodied", "monocular"):
        p = r[proto]
        print(
            f"\n{proto}: IoU {p['iou']:.2f}  mIoU {p['miou']:.2f}  precision {p['precision']:.1f}  recall {p['recall']:.1f}"
        )
        print("| " + " | ".join(names) + " |")
        print("|" + "---|" * len(names))
        print("| " + " | ".join(f"{p['per_class_iou'][k]:.1f}" for k in names) + " |")
        c = np.asarray(p["confusion"], dtype=np.float64)
        print(f"\n{proto} confusion, % of each true class's scored voxels (rows: truth; columns: prediction)")
        header = ["empty", *names]
        print("| truth \\ pred | " + " | ".join(header) + " |")
        print("|" + "---|" * (len(header) + 1))
        for g in range(NUM_CLASSES):
            row = c[g] / max(c[g].sum(), 1) * 100
            print(f"| {header[g]} | " + " | ".join(f"{v:.0f}" for v in row) + " |")
    fp = r["fp_by_distance_voxels"]
    total = max(sum(fp.values()), 1)
    print("\nembodied false positives by distance to the nearest true surface (voxels of 0.08 m):")
    print("  " + ", ".join(f"{k}: {v / total * 100:.1f} %" for k, v in fp.items()) + f"  (total {total})")
    print("\nprior range error by true range band (m): band: MAE / bias (cells)")
    for band, e in r["prior_range_error_m"].items():
        print(f"  {band}: {e['mae']:.3f} / {e['bias']:+.3f} ({e['cells']})")
    o = r["opacity"]
    for k in ("true", "false"):
        qs = ", ".join(f"{v:.4f}" for v in o[k]["quantiles"])
        print(
            f"opacity of {k} Gaussians (n={o[k]['count']}): quantiles 5/25/50/75/95 % = {qs}; below 0.01: {o[k]['below_tau'] * 100:.1f} %"
        )
    print("share of each predicted class's Gaussians below 0.01 (pruned by the paper's rule):")
    print("  " + ", ".join(f"{k}: {v * 100:.0f} %" for k, v in o["pruned_share_by_predicted_class"].items()))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoints", nargs="+")
    p.add_argument("--data", required=True)
    p.add_argument("--max-sequences", type=int, default=8)
    p.add_argument("--frame-stride", type=int, default=6)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument(
        "--rule",
        choices=["checkpoint", "argmax"],
        default="checkpoint",
        help="embodied decision rule: the checkpoint's mapper_defaults, or the paper's argmax over 16 anchors",
    )
    p.add_argument("--out", default=None, help="JSON file for every figure")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    torch.set_num_threads(args.threads)
    data = SequenceDataset(args.data)
    results = [diagnose(c, data, args.max_sequences, args.frame_stride, args.rule) for c in args.checkpoints]
    for r in results:
        _print(r)
    if args.out:
        Path(args.out).write_text(json.dumps({"data": args.data, "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
