"""The decision rule from splatted probabilities to class ids (argmax, or an occupancy threshold)."""

from __future__ import annotations

import pytest
import torch

from perception.splatting.fields import check_occupancy_threshold, labels_from_probabilities


def _rows(*rows: list[float]) -> torch.Tensor:  # -> [R, 12], each row padded with zeros
    out = torch.zeros(len(rows), 12)
    for i, r in enumerate(rows):
        out[i, : len(r)] = torch.tensor(r)
    return out


def test_no_threshold_is_the_argmax():
    probs = torch.softmax(torch.randn(4, 5, 6, 12, generator=torch.Generator().manual_seed(0)), dim=-1)
    assert torch.equal(labels_from_probabilities(probs), probs.argmax(-1))


def test_threshold_decides_occupancy_then_the_best_semantic_class():
    # row 0: empty wins the argmax (0.40) but occupancy is 0.60; row 1: class 3 wins at occupancy 0.65
    spread = [0.40] + [0.06] * 9 + [0.03, 0.03]
    probs = _rows(spread, [0.35, 0.05, 0.10, 0.50])
    assert labels_from_probabilities(probs).tolist() == [0, 3]
    assert labels_from_probabilities(probs, 0.5).tolist() == [1, 3]  # both occupied; first best class
    assert labels_from_probabilities(probs, 0.62).tolist() == [0, 3]
    assert labels_from_probabilities(probs, 0.7).tolist() == [0, 0]


def test_labels_keep_the_shape_and_device():
    probs = torch.full((2, 3, 4, 12), 1.0 / 12)
    out = labels_from_probabilities(probs, 0.9)
    assert out.shape == (2, 3, 4) and out.dtype == torch.int64
    assert (out == 1).all()  # occupancy 11/12 > 0.9; ties between classes go to the first
    assert not labels_from_probabilities(probs, 0.95).any()


@pytest.mark.parametrize("bad", [0.0, 1.0, -0.1, 1.5, True, "0.9", float("nan")])
def test_bad_thresholds_are_named_errors(bad):
    with pytest.raises(ValueError, match=r"Owner\.field"):
        check_occupancy_threshold(bad, "Owner.field")


@pytest.mark.parametrize("good", [None, 0.5, 0.99])
def test_good_thresholds_pass(good):
    check_occupancy_threshold(good, "Owner.field")
