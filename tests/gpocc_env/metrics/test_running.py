"""The running confusion matrix against a fresh count of every voxel, step by step."""

from __future__ import annotations

import numpy as np
import pytest

from gpocc_env.core.classes import IGNORE
from gpocc_env.envs.rewards import binary_iou
from gpocc_env.metrics.occupancy import OccupancyMetrics
from gpocc_env.metrics.running import RunningConfusion


def test_running_counts_equal_a_fresh_count_as_prediction_and_mask_change():
    rng = np.random.default_rng(0)
    shape = (12, 10, 8)
    gt = rng.integers(0, 12, shape).astype(np.uint8)
    gt[rng.random(shape) < 0.1] = IGNORE
    running, scene = RunningConfusion(gt), RunningConfusion(gt)
    pred = np.zeros(shape, dtype=np.uint8)
    mask = np.zeros(shape, dtype=bool)
    for step in range(12):
        flip = rng.random(shape) < 0.05  # a few voxels change class, a few more become observed
        pred[flip] = rng.integers(0, 12, int(flip.sum()))
        mask |= rng.random(shape) < 0.08
        if step == 6:
            mask[:3] = False  # and some stop being scored
        changed = running.update(pred, mask)
        fresh = OccupancyMetrics()
        fresh.update(pred, gt, mask)
        np.testing.assert_array_equal(running.metrics.confusion, fresh.confusion)
        assert 0 < changed <= int(flip.sum()) + int(mask.sum()) + 3 * 10 * 8
        scene.update(pred)
        assert scene.binary_iou() == pytest.approx(binary_iou(pred, gt))
    assert running.update(pred, mask) == 0  # nothing changed: nothing recounted
    assert 0.0 < running.metrics.iou() < 1.0 and 0.0 < running.metrics.miou() < 1.0
    running.reset()
    assert running.metrics.confusion.sum() == 0


def test_bad_shapes_and_ids_are_named():
    gt = np.zeros((4, 4, 4), dtype=np.uint8)
    running = RunningConfusion(gt)
    with pytest.raises(ValueError, match="shape"):
        running.update(np.zeros((4, 4, 3), dtype=np.uint8))
    with pytest.raises(ValueError, match="pred ids"):
        running.update(np.full((4, 4, 4), 12, dtype=np.uint8))
    with pytest.raises(ValueError, match="gt ids"):
        RunningConfusion(np.full((2, 2, 2), 40, dtype=np.uint8))
    assert RunningConfusion(gt).binary_iou() == 0.0
