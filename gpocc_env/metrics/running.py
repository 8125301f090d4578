"""A confusion matrix over one scene kept up to date as the prediction and the scored mask change.

The env scores its mapper every step (``info_metrics=True``, the occupancy reward): the embodied
IoU / mIoU on the voxels observed so far and the binary IoU on the whole scene grid
(:mod:`gpocc_env.metrics.occupancy`). Between two steps only a few voxels change class or become
observed, so :class:`RunningConfusion` keeps the previous prediction and mask and moves only the
voxels that differ from one cell of the confusion matrix to another: finding them is one
byte-wise comparison of the arrays, the counting follows the changes.
"""

from __future__ import annotations

import numpy as np

from gpocc_env.core.classes import IGNORE, NUM_CLASSES
from gpocc_env.metrics.occupancy import OccupancyMetrics


class RunningConfusion:
    """Confusion counts ``[gt, pred]`` of a changing prediction against a fixed ground truth.

    Args:
        gt: ``[X, Y, Z]`` ground-truth class ids (``ignore_index`` voxels are never scored).
        num_classes: Labels including empty (12).
        ignore_index: Ground-truth label that is not scored (255).
    """

    def __init__(self, gt: np.ndarray, num_classes: int = NUM_CLASSES, ignore_index: int = IGNORE) -> None:
        self.metrics = OccupancyMetrics(num_classes, ignore_index)
        self.shape = gt.shape
        self._gt = np.ascontiguousarray(gt, dtype=np.uint8).reshape(-1)
        valid = self._gt != ignore_index
        if valid.any() and int(self._gt[valid].max()) >= num_classes:
            raise ValueError(
                f"RunningConfusion: gt ids must be < {num_classes} or {ignore_index}, got {self._gt[valid].max()}"
            )
        self._valid = valid
        self._gt_code = self._gt.astype(np.int64) * num_classes
        self.reset()

    def reset(self) -> None:
        """Nothing predicted (all empty) and nothing scored."""
        self._pred = np.zeros_like(self._gt)
        self._scored = np.zeros_like(self._valid)
        self.metrics.reset()

    def update(
        self,
        pred: np.ndarray,  # [X, Y, Z] class ids in [0, num_classes)
        mask: np.ndarray | None = None,  # [X, Y, Z] bool voxels to score; None = every valid voxel
    ) -> int:
        """Bring the counts to ``pred`` scored on ``mask``; returns how many voxels changed."""
        if pred.shape != self.shape or (mask is not None and mask.shape != self.shape):
            raise ValueError(
                f"RunningConfusion.update: pred / mask must have the ground truth's shape {self.shape}, "
                f"got {pred.shape}" + ("" if mask is None else f" / {mask.shape}")
            )
        pred = np.ascontiguousarray(pred).reshape(-1)
        scored = self._valid if mask is None else (np.asarray(mask, dtype=bool).reshape(-1) & self._valid)
        changed = np.flatnonzero((pred != self._pred) | (scored != self._scored))
        if changed.size == 0:
            return 0
        new_pred = pred[changed].astype(np.int64)
        n = self.metrics.num_classes
        if new_pred.size and (new_pred.min() < 0 or new_pred.max() >= n):
            raise ValueError(f"RunningConfusion.update: pred ids must be in [0, {n}), got {new_pred.max()}")
        code = self._gt_code[changed]
        was, now = self._scored[changed], scored[changed]
        confusion = self.metrics.confusion.reshape(-1)
        confusion -= np.bincount(code[was] + self._pred[changed][was], minlength=n * n)
        confusion += np.bincount(code[now] + new_pred[now], minlength=n * n)
        self._pred[changed] = new_pred
        self._scored[changed] = now
        return int(changed.size)

    def binary_iou(self) -> float:
        """Occupied vs empty IoU of the scored voxels; 0 when both are empty everywhere."""
        tp, fp, fn = self.metrics.binary_counts()
        union = tp + fp + fn
        return tp / union if union else 0.0
