"""Benchmark: calibrate the embodied decision rule (threshold x carving x merge radius) on train.

Streams the chosen sequences of the calibration split (the train split: val stays unseen) through a
checkpoint's mapper once, replays the model's outputs for every carving margin and memory merge
radius and scores every
occupancy threshold on the same memory (:func:`perception.evaluation.calibration.calibrate_embodied`).
``--prune-tau`` scores the checkpoint with another opacity-pruning threshold; ``--anchors-per-ray``
adds the learned mapper's per-ray budget as an axis.
Prints IoU, mIoU, precision and recall per setting and the best one by IoU, and writes the summed
confusion matrices as JSON so that runs over disjoint sequences in parallel processes can be merged.

Run:
    .venv/bin/python benchmarks/embodied_calibration.py CKPT --data TRAIN_DIR --sequences 0-3 --out a.json
    .venv/bin/python benchmarks/embodied_calibration.py --merge a.json b.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from perception.data.datasets import SequenceDataset
from perception.evaluation.calibration import CalibrationResult, calibrate_embodied
from perception.evaluation.methods import load_model

THRESHOLDS = "none,0.9,0.95,0.98,0.99,0.995,0.998"
CARVING_MARGINS = "none,0.08,0.16,0.24"


def parse_values(text: str) -> list[float | None]:
    """``"none,0.9"`` -> ``[None, 0.9]``."""
    return [None if v.strip().lower() == "none" else float(v) for v in text.split(",")]


def parse_sequences(text: str) -> list[int]:
    """``"0-3,8"`` -> ``[0, 1, 2, 3, 8]``."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def print_table(result: CalibrationResult) -> None:
    print(f"sequences {result.sequences}")
    print("| setting | IoU | mIoU | precision | recall |\n|---|:-:|:-:|:-:|:-:|")
    for r in result.rows():
        print(
            f"| {r['setting']} | {r['iou']:.2f} | {r['miou']:.2f} | {r['precision']:.1f} | {r['recall']:.1f} |"
        )
    best = result.best()
    print(f"best by IoU: {best['setting']} (IoU {best['iou']:.2f}, mIoU {best['miou']:.2f})")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("checkpoint", nargs="?", help="model checkpoint (.pt)")
    p.add_argument("--data", help="calibration data set folder (the train split)")
    p.add_argument("--sequences", default="0-7", help="sequence indices, e.g. 0-3,8")
    p.add_argument("--thresholds", default=THRESHOLDS, help="occupancy thresholds; none = argmax")
    p.add_argument("--carving-margins", default=CARVING_MARGINS, help="metres; none = carving off")
    p.add_argument(
        "--merge-radii", default="none", help="memory merge radii, metres; none = the default (0.02)"
    )
    p.add_argument(
        "--anchors-per-ray",
        default="none",
        help="the mapper's per-ray budgets, e.g. none,4,2 (none = all K anchors, the paper)",
    )
    p.add_argument(
        "--prune-tau", type=float, default=None, help="opacity-pruning threshold (default: the checkpoint's)"
    )
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", help="write the confusion matrices here (JSON)")
    p.add_argument("--merge", nargs="+", metavar="JSON", help="print the table of these runs merged")
    args = p.parse_args()
    if args.merge:
        result = CalibrationResult.from_dict(json.loads(Path(args.merge[0]).read_text()))
        for path in args.merge[1:]:
            result.merge(CalibrationResult.from_dict(json.loads(Path(path).read_text())))
        print_table(result)
        return
    if not args.checkpoint or not args.data:
        p.error("give a checkpoint and --data (or --merge JSON ...)")
    torch.set_num_threads(args.threads)
    result = calibrate_embodied(
        load_model(args.checkpoint, prune_tau=args.prune_tau),
        SequenceDataset(args.data),
        parse_sequences(args.sequences),
        parse_values(args.thresholds),
        parse_values(args.carving_margins),
        parse_values(args.merge_radii),
        anchors_per_ray=[None if v is None else int(v) for v in parse_values(args.anchors_per_ray)],
    )
    if args.out:
        Path(args.out).write_text(json.dumps(result.to_dict()))
    print_table(result)


if __name__ == "__main__":
    main()
