"""The opacity target and the sparsity penalty (perception/losses/opacity.py) against their per-Gaussian references."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gpocc_env.core.grid import VoxelGridSpec
from perception.losses import LossConfig
from perception.losses.opacity import (
    occlusion_weights,
    opacity_sparsity,
    opacity_sparsity_reference,
    opacity_surface_loss,
    opacity_surface_loss_reference,
    surface_targets,
)


def _grid() -> VoxelGridSpec:
    yaw = 0.5
    rotation = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    return VoxelGridSpec(
        origin=np.array([0.2, -0.4, 0.0]), voxel_size=0.25, shape=(6, 5, 4), rotation=rotation
    )


def _scene(seed: int):
    gen = torch.Generator().manual_seed(seed)
    labels = torch.randint(0, 12, (6, 5, 4), generator=gen)
    labels[0, 0, :] = 255  # unknown
    mask = torch.rand(6, 5, 4, generator=gen) > 0.2
    grid = _grid()
    local = torch.rand(200, 3, generator=gen, dtype=torch.float64) * torch.tensor([2.0, 1.7, 1.3]) - 0.1
    means = local @ torch.tensor(grid.rotation).T + torch.tensor(grid.origin)  # some fall outside
    opacities = torch.rand(200, generator=gen, dtype=torch.float64).requires_grad_(True)
    return means, opacities, labels, mask, grid


def test_the_loss_equals_the_per_gaussian_reference_forward_and_backward():
    means, opacities, labels, mask, grid = _scene(4)
    fast, n_fast = opacity_surface_loss(means, opacities, labels, mask, grid)
    slow, n_slow = opacity_surface_loss_reference(means, opacities, labels, mask, grid)
    assert n_fast == n_slow and 0 < n_fast < 200  # some are outside, unknown or outside the frustum
    torch.testing.assert_close(fast, slow, atol=1e-10, rtol=1e-9)
    (g_fast,) = torch.autograd.grad(fast, opacities)
    (g_slow,) = torch.autograd.grad(slow, opacities)
    torch.testing.assert_close(g_fast, g_slow, atol=1e-10, rtol=1e-9)


def test_targets_say_occupied_or_empty_and_skip_what_is_not_scored():
    grid = VoxelGridSpec(origin=np.zeros(3), voxel_size=1.0, shape=(2, 1, 1))
    labels = torch.tensor([0, 7]).view(2, 1, 1)
    mask = torch.ones(2, 1, 1, dtype=torch.bool)
    means = torch.tensor([[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [2.5, 0.5, 0.5]])  # empty, occupied, outside
    target, scored = surface_targets(means, labels, mask, grid)
    assert target[:2].tolist() == [0.0, 1.0] and scored.tolist() == [True, True, False]
    mask[1] = False
    assert surface_targets(means, labels, mask, grid)[1].tolist() == [True, False, False]
    # an opaque Gaussian on the surface and a faint one in empty space cost little; the reverse, much
    good, _ = opacity_surface_loss(
        means[:2], torch.tensor([0.1, 0.9]), labels, torch.ones(2, 1, 1).bool(), grid
    )
    bad, _ = opacity_surface_loss(
        means[:2], torch.tensor([0.9, 0.1]), labels, torch.ones(2, 1, 1).bool(), grid
    )
    assert float(bad) > 5 * float(good)


@pytest.mark.parametrize("form", ["l1", "log", "log_occluded"])
def test_the_sparsity_equals_its_per_gaussian_reference_forward_and_backward(form):
    gen = torch.Generator().manual_seed(7)
    sizes, k = ((30, 1, 12), 1) if form != "log_occluded" else ((30, 3, 12), 3)  # whole rays of K = 3
    frames = [torch.rand(n, generator=gen, dtype=torch.float64).requires_grad_(True) for n in sizes]
    fast, slow = opacity_sparsity(frames, form, k), opacity_sparsity_reference(frames, form, k)
    torch.testing.assert_close(fast, slow, atol=1e-12, rtol=1e-10)
    for g_fast, g_slow in zip(
        torch.autograd.grad(fast, frames), torch.autograd.grad(slow, frames), strict=True
    ):
        torch.testing.assert_close(g_fast, g_slow, atol=1e-12, rtol=1e-10)


def test_the_log_sparsity_pulls_weak_gaussians_harder_than_opaque_ones():
    logits = torch.tensor([-3.0, 0.0, 3.0], dtype=torch.float64, requires_grad=True)  # a = 0.05, 0.5, 0.95
    for form in ("l1", "log"):
        assert float(opacity_sparsity([torch.ones(4)], form)) == pytest.approx(1.0)  # both: 1 at a = 1
        assert float(opacity_sparsity([torch.zeros(4)], form)) == pytest.approx(0.0)
    (l1,) = torch.autograd.grad(opacity_sparsity([torch.sigmoid(logits)], "l1"), logits)
    (log,) = torch.autograd.grad(opacity_sparsity([torch.sigmoid(logits)], "log"), logits)
    assert log[0] > log[1] > log[2] > 0  # the weak one is pulled hardest, the opaque one least
    assert log[0] > 3 * l1[0] and log[2] < l1[2] / 3  # where the L1 is weakest and strongest
    with pytest.raises(ValueError, match="opacity_sparsity must be one of"):
        LossConfig(opacity_sparsity="l0")
    with pytest.raises(ValueError, match="at least one frame"):
        opacity_sparsity([])


def test_the_occluded_form_spares_the_front_of_each_ray_and_pulls_what_it_hides():
    # two rays of K = 3, front to back: an opaque front (0.95) hides the rest; a faint front (0.02) does not
    logits = torch.tensor([3.0, 0.0, -3.0, -4.0, 0.0, -3.0], dtype=torch.float64, requires_grad=True)
    a = torch.sigmoid(logits)
    weights = occlusion_weights(a.reshape(2, 3))
    assert weights[:, 0].tolist() == [0.0, 0.0]  # nothing in front of the first Gaussian of a ray
    assert weights[0, 1] == pytest.approx(float(a[0])) and weights[0, 2] > 0.97
    assert weights[1, 1] < 0.02  # behind a faint front, a light pull; behind both, what they block together
    assert weights[1, 2] == pytest.approx(1.0 - float((1.0 - a[3]) * (1.0 - a[4])))
    (grad,) = torch.autograd.grad(opacity_sparsity([a], "log_occluded", 3), logits, retain_graph=True)
    (plain,) = torch.autograd.grad(opacity_sparsity([a], "log"), logits)
    assert grad[0] == 0.0 and grad[3] == 0.0  # the front Gaussians: no pull (weights carry no gradient)
    assert grad[1] == pytest.approx(float(plain[1]) * float(a[0]))  # the hidden one: the log pull, weighted
    assert grad[4] < 0.05 * plain[4]
    with pytest.raises(ValueError, match="K >= 2 anchors per ray and whole rays"):
        opacity_sparsity([a[:5]], "log_occluded", 3)
    with pytest.raises(ValueError, match="K >= 2"):
        opacity_sparsity([a], "log_occluded", 1)
