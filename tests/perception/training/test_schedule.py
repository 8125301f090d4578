"""Learning-rate schedule and the rank-sharded, step-indexed data order."""

from __future__ import annotations

import itertools
import math

import pytest

from perception.training import batch_indices, lr_factor


def test_lr_warmup_then_cosine():
    n, w, lo = 100, 10, 0.05
    f = [lr_factor(s, n, w, lo) for s in range(n)]
    assert f[0] == pytest.approx(1 / 11)
    assert all(b > a for a, b in itertools.pairwise(f[: w + 1]))  # linear ramp up
    assert f[w] == pytest.approx(1.0)
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(f[w:]))  # then decays
    mid = w + (n - w) // 2
    assert f[mid] == pytest.approx(lo + (1 - lo) * 0.5 * (1 + math.cos(math.pi * 0.5)), abs=1e-9)
    assert lr_factor(n, n, w, lo) == pytest.approx(lo)


def test_ranks_split_each_global_batch():
    n, b, world = 37, 3, 2
    for step in range(20):
        parts = [batch_indices(step, n, b, world, r, seed=5, stage=0) for r in range(world)]
        assert all(len(p) == b for p in parts)
        assert not set(parts[0]) & set(parts[1])
    # an epoch visits distinct items; the order is a pure function of the step
    per_epoch = n // (b * world)
    seen = [i for s in range(per_epoch) for r in range(world) for i in batch_indices(s, n, b, world, r, 5, 0)]
    assert len(seen) == len(set(seen))
    assert batch_indices(7, n, b, world, 1, 5, 0) == batch_indices(7, n, b, world, 1, 5, 0)
    assert batch_indices(7, n, b, world, 1, 5, 0) != batch_indices(7, n, b, world, 1, 6, 0)


def test_bad_rank():
    with pytest.raises(ValueError, match="rank"):
        batch_indices(0, 10, 1, 2, 2, 0, 0)
