"""Semantic occupancy metrics: IoU and per-class / mean IoU (docs/architecture.md §3 "Metrics").

True positives, false positives and false negatives are summed over a whole split (every frame
of the monocular protocol, every scene of the embodied one) and the ratios taken at the end, not
averaged per frame. IoU is binary: occupied (any class 1..11) against empty. mIoU is the mean of
the per-class IoUs over the 11 semantic classes; a class with no voxel in either the ground truth
or the prediction of the whole split has no IoU (NaN) and is left out of the mean.

Ratios are fractions in [0, 1]; :meth:`OccupancyMetrics.summary` reports percentages, as papers do.
"""

from __future__ import annotations

import numpy as np

from gpocc_env.core.classes import CLASS_NAMES, IGNORE, NUM_CLASSES


class OccupancyMetrics:
    """Accumulates a confusion matrix over a split.

    Args:
        num_classes: Number of labels including empty (12: ids 0..11).
        ignore_index: Ground-truth label of voxels that are not scored (255).
    """

    def __init__(self, num_classes: int = NUM_CLASSES, ignore_index: int = IGNORE):
        if num_classes < 2:
            raise ValueError(f"OccupancyMetrics: num_classes must be >= 2, got {num_classes}")
        if 0 <= ignore_index < num_classes:
            raise ValueError(f"OccupancyMetrics: ignore_index {ignore_index} collides with a class id")
        self.num_classes = int(num_classes)
        self.ignore_index = int(ignore_index)
        self.confusion = np.zeros((num_classes, num_classes), dtype=np.int64)  # [gt, pred]

    def reset(self) -> None:
        self.confusion[:] = 0

    def update(
        self,
        pred: np.ndarray,  # [...] int class ids 0..num_classes-1
        gt: np.ndarray,  # [...] int class ids, or ignore_index
        mask: np.ndarray | None = None,  # [...] bool, True = scored
    ) -> None:
        """Add the voxels of one frame or scene (``mask`` selects the scored ones, e.g. the frustum)."""
        pred = np.asarray(pred)
        gt = np.asarray(gt)
        if pred.shape != gt.shape:
            raise ValueError(f"OccupancyMetrics.update: pred shape {pred.shape} != gt shape {gt.shape}")
        keep = gt != self.ignore_index
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != gt.shape or mask.dtype != bool:
                raise ValueError(
                    f"OccupancyMetrics.update: mask must be bool of shape {gt.shape}, got {mask.dtype} {mask.shape}"
                )
            keep &= mask
        p = pred[keep].astype(np.int64)
        g = gt[keep].astype(np.int64)
        if p.size and (p.min() < 0 or p.max() >= self.num_classes):
            raise ValueError(
                f"OccupancyMetrics.update: pred ids must be in [0, {self.num_classes}), "
                f"got range [{p.min()}, {p.max()}] (map unknown predictions to a class first)"
            )
        if g.size and (g.min() < 0 or g.max() >= self.num_classes):
            raise ValueError(
                f"OccupancyMetrics.update: gt ids must be in [0, {self.num_classes}) or {self.ignore_index}, "
                f"got range [{g.min()}, {g.max()}]"
            )
        n = self.num_classes
        self.confusion += np.bincount(g * n + p, minlength=n * n).reshape(n, n)

    def merge(self, other: OccupancyMetrics) -> None:
        """Add another accumulator's counts (e.g. from a worker process)."""
        if other.num_classes != self.num_classes or other.ignore_index != self.ignore_index:
            raise ValueError("OccupancyMetrics.merge: accumulators differ in num_classes or ignore_index")
        self.confusion += other.confusion

    # --- counts -----------------------------------------------------------------------------
    @property
    def tp(self) -> np.ndarray:
        """``[num_classes]`` true positives per class id (index 0 = empty)."""
        return np.diag(self.confusion).copy()

    @property
    def fp(self) -> np.ndarray:
        return self.confusion.sum(axis=0) - np.diag(self.confusion)

    @property
    def fn(self) -> np.ndarray:
        return self.confusion.sum(axis=1) - np.diag(self.confusion)

    def binary_counts(self) -> tuple[int, int, int]:
        """``(tp, fp, fn)`` of occupied (class != 0) vs empty."""
        c = self.confusion
        tp = int(c[1:, 1:].sum())
        fp = int(c[0, 1:].sum())
        fn = int(c[1:, 0].sum())
        return tp, fp, fn

    # --- ratios -----------------------------------------------------------------------------
    def iou(self) -> float:
        """Binary occupancy IoU, fraction in [0, 1]; NaN when nothing is occupied in gt or pred."""
        tp, fp, fn = self.binary_counts()
        denom = tp + fp + fn
        return tp / denom if denom else float("nan")

    def per_class_iou(self) -> np.ndarray:
        """``[num_classes - 1]`` IoU of classes 1..num_classes-1 (fractions; NaN where unseen)."""
        tp, fp, fn = self.tp[1:], self.fp[1:], self.fn[1:]
        denom = (tp + fp + fn).astype(np.float64)
        out = np.full(len(tp), np.nan)
        np.divide(tp, denom, out=out, where=denom > 0)
        return out

    def miou(self) -> float:
        """Mean of :meth:`per_class_iou` over the classes seen in gt or pred (fraction); NaN if none."""
        per = self.per_class_iou()
        seen = ~np.isnan(per)
        return float(per[seen].mean()) if seen.any() else float("nan")

    def summary(self) -> dict:
        """Percentages and counts: ``{"iou", "miou", "per_class": {name: %}, "tp", "fp", "fn", "num_voxels"}``."""
        names = (
            CLASS_NAMES[1 : self.num_classes]
            if self.num_classes == NUM_CLASSES
            else [f"class_{i}" for i in range(1, self.num_classes)]
        )
        tp, fp, fn = self.binary_counts()
        return {
            "iou": 100.0 * self.iou(),
            "miou": 100.0 * self.miou(),
            "per_class": {
                name: 100.0 * float(v) for name, v in zip(names, self.per_class_iou(), strict=True)
            },
            "tp": tp,
            "fp": fp,
            "fn": fn,
            "num_voxels": int(self.confusion.sum()),
        }


def occupancy_counts_reference(
    pred: np.ndarray, gt: np.ndarray, num_classes: int = NUM_CLASSES, ignore_index: int = IGNORE
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Slow per-class reference: ``(tp, fp, fn)`` per class id by boolean masks."""
    keep = gt != ignore_index
    tp = np.array([np.sum((pred == c) & (gt == c) & keep) for c in range(num_classes)])
    fp = np.array([np.sum((pred == c) & (gt != c) & keep) for c in range(num_classes)])
    fn = np.array([np.sum((pred != c) & (gt == c) & keep) for c in range(num_classes)])
    return tp, fp, fn
