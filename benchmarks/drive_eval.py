"""Prints the nuScenes-layout table of the surround mappers on held-out streets (``benchmarks/results/drive.md``).

Rows: the shipped GPOcc++ drive checkpoint with its fusion as trained (the six views of a step
attend to each other and to the cached past steps), the same checkpoint with the fusion restricted
at inference (views of the step only; each view alone = multi-view fusion off; these are inference
ablations of one checkpoint, not trained ablations), the depth back-projection baseline and the
oracle (:mod:`gpocc_env.mappers.surround`). ``--trained-without-fusion CKPT`` adds the trained
ablation: a model trained with the fusion off (``--model '{"fusion": "none"}'``: each view alone, no
temporal cache), with the same data, steps, seed and every other setting as the shipped one, and the
per-sequence difference of the shipped model minus it. Scored by :mod:`perception.drive.evaluate`.

    PYOPENGL_PLATFORM=egl OMP_NUM_THREADS=1 .venv/bin/python benchmarks/drive_eval.py \
        --data /work/gpocc_data/drive/val --out benchmarks/results/drive.md \
        --trained-without-fusion assets/checkpoints/gpocc_pp_drive_no_fusion.pt
"""

from __future__ import annotations

import argparse
import logging
import platform
import sys
from pathlib import Path

import torch

from assets import ASSETS_DIR
from gpocc_env.mappers.surround import DepthBackprojectionMapper, SurroundOracleMapper
from perception.drive.evaluate import DriveResult, evaluate_mapper, nuscenes_table, paired_difference
from perception.drive.mapper import DRIVE_CHECKPOINT_NAME, SurroundGPOccMapper

ROWS = {
    "gpocc": "GPOcc++ (shipped checkpoint; fusion: 6 views + temporal cache)",
    "multiview": "GPOcc++, same checkpoint, inference without the temporal cache (6 views of the step)",
    "per_view": "GPOcc++, same checkpoint, multi-view fusion off at inference (each view alone)",
    "trained_no_fusion": "GPOcc++ trained with the fusion off (each view alone; same data, steps and seed)",
    "backprojection": "Depth back-projection (rendered depth, class by height)",
    "oracle": "Oracle (rendered depth + rendered labels)",
}

HEADER = """# GPOcc++ on the streets (`GPOcc/Drive-v0`): the paper's nuScenes table layout

Written by `benchmarks/drive_eval.py` (command below). Held-out streets: the val split of
`perception.data.drive` (street seeds disjoint from train), every step of every sequence, the six
views of a step streamed through each mapper; every voxel of the step's ego grid is scored (100 x 100
x 16 at 0.5 m unless the data set was built with `--ego-grid surroundocc`), confusion counts summed
over all steps before the ratios (`perception.drive.evaluate`). Percentages. The rows "same
checkpoint ... at inference" restrict the trained fusion at inference; the row "trained with the
fusion off" is the trained ablation: a second model trained from the same seed on the same data for
the same steps with `fusion` none (`python -m perception.drive.train ... --model '{"fusion":
"none"}'`; shipped as `assets/checkpoints/gpocc_pp_drive_no_fusion.pt`), its occupancy rule
calibrated on train as the shipped model's (`benchmarks/drive_calibration.py --write`). Spreads
are over the held-out sequences (paired by sequence). For scale only: the paper reports
33.28 IoU / 20.78 mIoU for GPOcc++ on nuScenes (other data, another backbone, 20 epochs on GPUs).
"""


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument(
        "--data", required=True, help="held-out drive data set (python -m perception.data.drive --split val)"
    )
    p.add_argument("--checkpoint", default=str(ASSETS_DIR / "checkpoints" / DRIVE_CHECKPOINT_NAME))
    p.add_argument(
        "--trained-without-fusion",
        default=None,
        help="checkpoint of the model trained with fusion none (adds the trained ablation row)",
    )
    p.add_argument("--max-sequences", type=int, default=None)
    p.add_argument(
        "--rows", nargs="+", default=[k for k in ROWS if k != "trained_no_fusion"], choices=list(ROWS)
    )
    p.add_argument("--out", default=None, help="also write the table (markdown) here")
    a = p.parse_args(argv)
    if a.trained_without_fusion is not None:
        if not Path(a.trained_without_fusion).is_file():
            p.error(f"--trained-without-fusion: no checkpoint at {a.trained_without_fusion}")
        if "trained_no_fusion" not in a.rows:
            a.rows.insert(a.rows.index("gpocc") + 1 if "gpocc" in a.rows else 0, "trained_no_fusion")
    elif "trained_no_fusion" in a.rows:
        p.error("--rows trained_no_fusion needs --trained-without-fusion CKPT")
    logging.basicConfig(level=logging.WARNING)
    torch.set_num_threads(1)
    makers = {
        "gpocc": lambda: SurroundGPOccMapper.from_checkpoint(a.checkpoint, fusion="full"),
        "multiview": lambda: SurroundGPOccMapper.from_checkpoint(a.checkpoint, fusion="multiview"),
        "per_view": lambda: SurroundGPOccMapper.from_checkpoint(a.checkpoint, fusion="per_view"),
        "trained_no_fusion": lambda: SurroundGPOccMapper.from_checkpoint(a.trained_without_fusion),
        "backprojection": DepthBackprojectionMapper,
        "oracle": SurroundOracleMapper,
    }
    results: dict[str, DriveResult] = {}
    for key in a.rows:
        results[ROWS[key]] = r = evaluate_mapper(makers[key], a.data, a.max_sequences, desc=key)
        print(
            f"{key}: IoU {r.iou:.2f} mIoU {r.miou:.2f} ({r.steps} steps, {r.seconds_per_step:.3f} s/step)",
            flush=True,
        )
    table = nuscenes_table(results)
    spread = []
    for key in ("trained_no_fusion", "multiview", "per_view"):
        if "gpocc" in a.rows and key in a.rows:
            iou, iou_sd, miou, miou_sd = paired_difference(results[ROWS["gpocc"]], results[ROWS[key]])
            spread.append(
                f"- shipped GPOcc++ minus `{key}`, per sequence ({len(results[ROWS[key]].per_sequence)} sequences): "
                f"IoU {iou:+.2f} +- {iou_sd:.2f}, mIoU {miou:+.2f} +- {miou_sd:.2f} (mean +- std, points)"
            )
    seconds = [
        f"- {key}: {results[ROWS[key]].seconds_per_step:.3f} s per step (update + labels)" for key in a.rows
    ]
    table = "\n".join([table, "", *spread, *seconds])
    steps = next(iter(results.values())).steps
    note = (
        f"{steps} held-out steps ({a.data}); checkpoint {a.checkpoint}"
        + (f", trained without fusion {a.trained_without_fusion}" if a.trained_without_fusion else "")
        + "; "
        f"{platform.processor() or platform.machine()}, torch {torch.__version__}, 1 thread; "
        f"command: {' '.join([Path(sys.argv[0]).as_posix(), *(argv if argv is not None else sys.argv[1:])])}"
    )
    print(table)
    print(note)
    if a.out:
        Path(a.out).write_text(f"{HEADER}\n{table}\n\n{note}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
