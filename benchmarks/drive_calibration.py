"""Calibrates the occupancy threshold of the drive checkpoint on train sequences and prints the sweep.

Each rule (argmax, or ``1 - p_empty > tau``) is scored on the same probabilities of the first
``--sequences`` train sequences (never the held-out val streets); the rule with the highest
IoU + mIoU is printed as the checkpoint's ``occupancy_threshold`` (``--write`` stores it in the
checkpoint's ``surround_mapper_defaults``, the weights unchanged).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/drive_calibration.py --data /work/gpocc_data/drive/train \
        --checkpoint assets/checkpoints/gpocc_pp_drive.pt --sequences 3
"""

from __future__ import annotations

import argparse

import torch

from perception.checkpoints import load_checkpoint, save_checkpoint
from perception.drive.evaluate import threshold_sweep
from perception.drive.mapper import DEFAULTS_KEY, SurroundGPOccMapper

TAUS: tuple[float | None, ...] = (None, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", required=True, help="train drive data set")
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--sequences", type=int, default=3)
    p.add_argument(
        "--write", action="store_true", help="store the best rule in the checkpoint's mapper defaults"
    )
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    sweep = threshold_sweep(
        lambda: SurroundGPOccMapper.from_checkpoint(a.checkpoint, occupancy_threshold=None),
        a.data,
        TAUS,
        a.sequences,
    )
    for tau, r in sweep.items():
        print(f"tau {tau}: IoU {r.iou:.2f} mIoU {r.miou:.2f} ({r.steps} train steps)")
    best = max(sweep, key=lambda t: sweep[t].iou + sweep[t].miou)
    print(f"best occupancy_threshold: {best} (IoU {sweep[best].iou:.2f}, mIoU {sweep[best].miou:.2f})")
    if a.write:
        loaded = load_checkpoint(a.checkpoint)
        extra = dict(loaded.extra)
        extra[DEFAULTS_KEY] = {**dict(extra.get(DEFAULTS_KEY) or {}), "occupancy_threshold": best}
        save_checkpoint(a.checkpoint, loaded.model, extra=extra)
        print(f"wrote occupancy_threshold={best} into {a.checkpoint}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
