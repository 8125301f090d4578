"""OccupancyMetrics: counts against the per-class reference, split accumulation, summary."""

from __future__ import annotations

import numpy as np
import pytest

from gpocc_env.metrics import OccupancyMetrics
from gpocc_env.metrics.occupancy import occupancy_counts_reference


def _random_pair(seed: int, shape=(12, 10, 8)):
    rng = np.random.default_rng(seed)
    gt = rng.integers(0, 12, shape)
    gt[rng.random(shape) < 0.1] = 255
    pred = np.where(rng.random(shape) < 0.6, np.where(gt == 255, 0, gt), rng.integers(0, 12, shape))
    return pred, gt


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_counts_match_reference(seed):
    pred, gt = _random_pair(seed)
    m = OccupancyMetrics()
    m.update(pred, gt)
    tp, fp, fn = occupancy_counts_reference(pred, gt)
    np.testing.assert_array_equal(m.tp, tp)
    np.testing.assert_array_equal(m.fp, fp)
    np.testing.assert_array_equal(m.fn, fn)
    per = m.per_class_iou()
    np.testing.assert_allclose(per, tp[1:] / (tp[1:] + fp[1:] + fn[1:]), rtol=1e-12)
    keep = gt != 255
    occ_p, occ_g = (pred != 0) & keep, (gt != 0) & keep
    iou = (occ_p & occ_g).sum() / (occ_p | occ_g).sum()
    assert m.iou() == pytest.approx(iou, rel=1e-12)
    assert m.miou() == pytest.approx(per.mean(), rel=1e-12)


def test_split_sums_counts_not_per_frame_ratios():
    # Frame A: 1 TP of 1 voxel; frame B: 0 TP of 3 voxels. Split IoU = 1/4, not mean(1, 0) = 0.5.
    m = OccupancyMetrics()
    m.update(np.array([5]), np.array([5]))
    m.update(np.array([0, 0, 5]), np.array([5, 5, 0]))
    assert m.iou() == pytest.approx(0.25)
    assert m.per_class_iou()[4] == pytest.approx(0.25)


def test_mask_and_ignore_exclude_voxels():
    pred = np.array([1, 2, 3, 3])
    gt = np.array([1, 255, 4, 3])
    m = OccupancyMetrics()
    m.update(pred, gt, mask=np.array([True, True, False, True]))
    assert m.summary()["num_voxels"] == 2
    assert m.iou() == 1.0 and m.miou() == 1.0


def test_unseen_classes_are_nan_and_left_out_of_miou():
    m = OccupancyMetrics()
    m.update(np.array([1, 1, 0]), np.array([1, 2, 0]))
    per = m.per_class_iou()
    assert per[0] == pytest.approx(0.5) and per[1] == 0.0
    assert np.isnan(per[2:]).all()
    assert m.miou() == pytest.approx(0.25)
    s = m.summary()
    assert s["miou"] == pytest.approx(25.0) and s["per_class"]["ceiling"] == pytest.approx(50.0)
    assert set(s) >= {"iou", "miou", "per_class", "tp", "fp", "fn"} and len(s["per_class"]) == 11


def test_merge_equals_one_accumulator():
    a, b, both = OccupancyMetrics(), OccupancyMetrics(), OccupancyMetrics()
    for seed, acc in [(3, a), (4, b)]:
        pred, gt = _random_pair(seed)
        acc.update(pred, gt)
        both.update(pred, gt)
    a.merge(b)
    np.testing.assert_array_equal(a.confusion, both.confusion)


def test_empty_accumulator_is_nan():
    m = OccupancyMetrics()
    assert np.isnan(m.iou()) and np.isnan(m.miou())


@pytest.mark.parametrize(
    ("pred", "gt", "mask", "match"),
    [
        (np.zeros(3), np.zeros(4), None, "shape"),
        (np.array([12]), np.array([1]), None, "pred ids"),
        (np.array([1]), np.array([13]), None, "gt ids"),
        (np.array([1]), np.array([1]), np.array([1]), "mask"),
    ],
)
def test_bad_input_raises(pred, gt, mask, match):
    with pytest.raises(ValueError, match=match):
        OccupancyMetrics().update(pred, gt, mask)
