"""Evaluation on held-out streets in the paper's nuScenes table layout (IoU, mIoU, 16 class IoUs).

Each method is a surround mapper (:class:`~gpocc_env.mappers.protocol.Mapper` over the 17 outdoor
classes) streamed through every sequence of a drive data set (:mod:`perception.data.drive`, the val
split: street seeds disjoint from train): ``reset`` at the start of a sequence, ``update`` with the
six frames of each step, then its labels on that step's ego grid are scored against the ground truth.
As in SurroundOcc's protocol every voxel of the grid is scored and the confusion counts are summed
over all steps of the split before the ratios (:class:`gpocc_env.metrics.occupancy.OccupancyMetrics`:
IoU is occupied vs empty, mIoU the mean over the classes present in the ground truth or the
predictions of the split).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from gpocc_env.core.camera import CameraIntrinsics
from gpocc_env.core.classes import OUTDOOR_CLASS_NAMES, OUTDOOR_NUM_CLASSES
from gpocc_env.mappers.protocol import Frame, Mapper, occupancy_labels
from gpocc_env.metrics.occupancy import OccupancyMetrics
from perception.drive.dataset import DriveClipDataset, ego_grid_spec

logger = logging.getLogger(__name__)

# The paper's nuScenes table header (gpocc_pp.tex, tab:nuscenes_results), class ids 1..16 in order.
NUSCENES_COLUMNS: tuple[str, ...] = (
    "barrier",
    "bicycle",
    "bus",
    "car",
    "const. veh.",
    "motorcycle",
    "pedestrian",
    "traffic cone",
    "trailer",
    "truck",
    "drive. suf.",
    "other flat",
    "sidewalk",
    "terrain",
    "manmade",
    "vegetation",
)


@dataclass
class DriveResult:
    """One method's scores: percentages, per-class IoU (NaN: class absent from gt and prediction).

    ``per_sequence`` holds each sequence's own ``(IoU, mIoU)``, for the spread between sequences.
    """

    iou: float
    miou: float
    per_class: list[float]
    steps: int
    seconds_per_step: float
    per_sequence: list[tuple[float, float]] = field(default_factory=list)


def sequence_frames(seq: dict[str, np.ndarray], t: int) -> list[Frame]:
    """The six :class:`Frame` of step ``t`` of a stored drive sequence (labels included: the oracle reads them)."""
    frames = []
    for v in range(seq["rgb"].shape[1]):
        k = seq["intrinsics"][t, v]
        h, w = seq["rgb"].shape[2:4]
        intr = CameraIntrinsics(
            float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), int(w), int(h)
        )
        frames.append(
            Frame(
                seq["rgb"][t, v],
                seq["depth"][t, v],
                intr,
                seq["cam_to_world"][t, v].astype(np.float64),
                seq["labels"][t, v],
                v,
                t,
            )
        )
    return frames


def evaluate_mapper(
    make: Callable[[], Mapper], data_dir: str | Path, max_sequences: int | None = None, desc: str = ""
) -> DriveResult:
    """Stream every sequence of ``data_dir`` through a fresh ``make()`` mapper and score each step."""
    data = DriveClipDataset(data_dir, 1, None, keys=("labels",))
    metrics = OccupancyMetrics(num_classes=OUTDOOR_NUM_CLASSES)
    n = data.num_sequences if max_sequences is None else min(max_sequences, data.num_sequences)
    steps, seconds, per_sequence = 0, 0.0, []
    for s in tqdm(range(n), desc=desc or "drive eval", leave=False):
        seq = data.sequence(s)
        mapper = make()
        own = OccupancyMetrics(num_classes=OUTDOOR_NUM_CLASSES)
        try:
            for t in range(len(seq["rgb"])):
                grid = ego_grid_spec(seq["ego_grid_to_world"][t], data.grid)
                if t == 0:
                    mapper.reset(grid)
                t0 = time.perf_counter()
                mapper.update(sequence_frames(seq, t))
                pred = np.asarray(occupancy_labels(mapper, grid))
                seconds += time.perf_counter() - t0
                metrics.update(pred, seq["ego_labels"][t])
                own.update(pred, seq["ego_labels"][t])
                steps += 1
        finally:
            mapper.close()
        per_sequence.append((100.0 * own.iou(), 100.0 * own.miou()))
    to_pct = lambda v: 100.0 * float(v)  # noqa: E731
    return DriveResult(
        to_pct(metrics.iou()),
        to_pct(metrics.miou()),
        [to_pct(v) for v in metrics.per_class_iou()],
        steps,
        seconds / max(steps, 1),
        per_sequence,
    )


def threshold_sweep(
    make: Callable[[], Mapper],
    data_dir: str | Path,
    thresholds: Sequence[float | None],
    max_sequences: int | None = None,
) -> dict[float | None, DriveResult]:
    """Scores of one mapper's probabilities under each occupancy rule (None = argmax), in one pass.

    For the calibration of a checkpoint's ``occupancy_threshold`` on train sequences
    (:func:`perception.splatting.fields.labels_from_probabilities`).
    """
    import torch

    from perception.splatting.fields import labels_from_probabilities

    data = DriveClipDataset(data_dir, 1, None, keys=("labels",))
    metrics = {tau: OccupancyMetrics(num_classes=OUTDOOR_NUM_CLASSES) for tau in thresholds}
    n = data.num_sequences if max_sequences is None else min(max_sequences, data.num_sequences)
    steps = 0
    for s in tqdm(range(n), desc="threshold sweep", leave=False):
        seq = data.sequence(s)
        mapper = make()
        try:
            for t in range(len(seq["rgb"])):
                grid = ego_grid_spec(seq["ego_grid_to_world"][t], data.grid)
                if t == 0:
                    mapper.reset(grid)
                mapper.update(sequence_frames(seq, t))
                probs = torch.from_numpy(mapper.occupancy(grid))
                for tau, m in metrics.items():
                    m.update(labels_from_probabilities(probs, tau).numpy(), seq["ego_labels"][t])
                steps += 1
        finally:
            mapper.close()
    return {
        tau: DriveResult(
            100.0 * m.iou(), 100.0 * m.miou(), [100.0 * v for v in m.per_class_iou()], steps, 0.0
        )
        for tau, m in metrics.items()
    }


def paired_difference(a: DriveResult, b: DriveResult) -> tuple[float, float, float, float]:
    """``(mean, std)`` over sequences of ``a - b`` in IoU, then in mIoU (percentage points; std with ddof 1)."""
    d = np.asarray(a.per_sequence) - np.asarray(b.per_sequence)  # [S, 2]
    std = d.std(axis=0, ddof=1) if len(d) > 1 else np.full(2, np.nan)
    return float(d[:, 0].mean()), float(std[0]), float(d[:, 1].mean()), float(std[1])


def nuscenes_table(rows: dict[str, DriveResult]) -> str:
    """A markdown table in the paper's nuScenes layout (Method | IoU | mIoU | 16 classes), percentages."""
    assert len(NUSCENES_COLUMNS) == len(OUTDOOR_CLASS_NAMES) - 1

    def f(v: float) -> str:
        return "n/a" if math.isnan(v) else f"{v:.2f}"

    head = ["Method", "IoU", "mIoU", *NUSCENES_COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, r in rows.items():
        lines.append("| " + " | ".join([name, f(r.iou), f(r.miou), *(f(v) for v in r.per_class)]) + " |")
    return "\n".join(lines)
