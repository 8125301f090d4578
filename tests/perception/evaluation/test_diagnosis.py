"""benchmarks/perception_diagnosis.py: the false-positive distance bins against a brute-force reference."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

_PATH = Path(__file__).resolve().parents[3] / "benchmarks" / "perception_diagnosis.py"
_spec = importlib.util.spec_from_file_location("perception_diagnosis", _PATH)
diagnosis = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(diagnosis)


def _reference(pred, gt, scored):
    occ = np.argwhere((gt > 0) & (gt != 255))
    counts = np.zeros(len(diagnosis.FP_BINS), dtype=np.int64)
    for v in np.argwhere(scored & (pred > 0) & (gt == 0)):
        d = np.sqrt(((occ - v) ** 2).sum(axis=1)).min()
        for b, (lo, hi) in enumerate(diagnosis.FP_BINS):
            if (d > lo or lo == 0) and d <= hi:
                counts[b] += 1
                break
    return counts


def test_fp_distance_bins_match_brute_force():
    rng = np.random.default_rng(0)
    gt = np.zeros((14, 12, 9), dtype=np.uint8)
    gt[3:5, 2:9, 1:3] = 3
    gt[10, 10, 7] = 8
    gt[0, 0, 0] = 255  # unknown: neither a surface nor a false positive
    pred = rng.integers(0, 12, size=gt.shape).astype(np.uint8) * (rng.random(gt.shape) < 0.3)
    scored = rng.random(gt.shape) < 0.8
    got = diagnosis._fp_distances(pred, gt, scored)
    assert np.array_equal(got, _reference(pred, gt, scored))
    assert got.sum() == int((scored & (pred > 0) & (gt == 0)).sum())
