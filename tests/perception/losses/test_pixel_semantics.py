"""The per-pixel class target (perception/losses/pixel_semantics.py) against loop references."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from perception.losses.focal import IGNORE_INDEX
from perception.losses.pixel_semantics import block_classes, block_classes_reference, pixel_semantic_loss


def _labels(seed: int, b: int = 2, h: int = 8, w: int = 12) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    labels = torch.randint(0, 12, (b, h, w), generator=gen, dtype=torch.uint8)
    labels[0, :4, :4] = 0  # a block that sees no class
    labels[1, :4, 4:8] = 255  # one of unknown voxels
    labels[1, 4:, :4] = torch.tensor([3, 3, 5, 5] * 4, dtype=torch.uint8).reshape(4, 4)  # a tie: the lower id
    return labels


def test_block_classes_equal_the_loop_reference():
    for seed in range(3):
        labels = _labels(seed)
        got = block_classes(labels, 12)
        torch.testing.assert_close(got, block_classes_reference(labels, 12), atol=0, rtol=0)
    labels = _labels(0)
    got = block_classes(labels, 12)
    assert int(got[0, 0, 0]) == IGNORE_INDEX and int(got[1, 0, 1]) == IGNORE_INDEX and int(got[1, 1, 0]) == 3
    with pytest.raises(ValueError, match="divisible"):
        block_classes(labels[:, :6], 12)


def test_the_loss_equals_a_per_ray_cross_entropy_forward_and_backward():
    gen = torch.Generator().manual_seed(4)
    labels = _labels(1)
    sem = torch.randn(2, 2, 3, 4, 11, generator=gen, dtype=torch.float64, requires_grad=True)  # K = 4
    got = pixel_semantic_loss(sem, labels)
    target = block_classes_reference(labels, 12)
    terms = []
    for i in range(2):
        for v in range(2):
            for u in range(3):
                if int(target[i, v, u]) == IGNORE_INDEX:
                    continue
                for k in range(4):
                    terms.append(-F.log_softmax(sem[i, v, u, k], dim=-1)[int(target[i, v, u]) - 1])
    want = torch.stack(terms).mean()
    torch.testing.assert_close(got, want, atol=1e-12, rtol=1e-10)
    (g_got,) = torch.autograd.grad(got, sem)
    (g_want,) = torch.autograd.grad(want, sem)
    torch.testing.assert_close(g_got, g_want, atol=1e-12, rtol=1e-10)
    assert float(g_got[0, 0, 0].abs().sum()) == 0.0  # the ray that sees no class takes no gradient


def test_no_class_anywhere_gives_zero_with_a_gradient_path():
    sem = torch.randn(1, 2, 2, 3, 11, requires_grad=True)
    loss = pixel_semantic_loss(sem, torch.zeros(1, 8, 8, dtype=torch.uint8))
    assert float(loss.detach()) == 0.0
    loss.backward()
    assert sem.grad is not None
