from __future__ import annotations

import pytest
import torch

from gpocc_env.core.camera import CameraIntrinsics
from perception.losses import (
    LossConfig,
    class_weights_from_frequencies,
    depth_huber_loss,
    focal_loss,
    geo_scal_loss,
    lovasz_softmax,
    sem_scal_loss,
    total_loss,
)
from perception.losses.depth import depth_log_l1_reference
from perception.losses.focal import focal_loss_reference
from perception.losses.lovasz import lovasz_softmax_reference
from perception.losses.scal import geo_scal_loss_reference, sem_scal_loss_reference
from perception.priors.sensor_depth import downsample_depth_to_range


def _random_case(p: int = 40, c: int = 12, seed: int = 0, ignore: bool = True):
    gen = torch.Generator().manual_seed(seed)
    logits = torch.randn(p, c, generator=gen, dtype=torch.float64, requires_grad=True)
    target = torch.randint(0, c, (p,), generator=gen)
    if ignore:
        target[::7] = 255
    return logits, target


def _one_hot(target: torch.Tensor, c: int = 12) -> torch.Tensor:
    return torch.nn.functional.one_hot(target, c).double()


def test_focal_matches_reference_forward_and_backward():
    logits, target = _random_case()
    weights = class_weights_from_frequencies(torch.arange(1.0, 13.0)).double()
    for cw in (None, weights):
        a = focal_loss(torch.softmax(logits, -1), target, class_weights=cw)
        (ga,) = torch.autograd.grad(a, logits)
        b = focal_loss_reference(torch.softmax(logits, -1), target, class_weights=cw)
        (gb,) = torch.autograd.grad(b, logits)
        torch.testing.assert_close(a, b, atol=1e-12, rtol=1e-10)
        torch.testing.assert_close(ga, gb, atol=1e-12, rtol=1e-10)


def test_focal_value_on_a_hand_case():
    probs = torch.tensor([[0.5, 0.5], [0.9, 0.1]])
    loss = focal_loss(probs, torch.tensor([0, 255]), alpha=0.25, gamma=2.0)
    assert float(loss) == pytest.approx(0.25 * 0.25 * -torch.log(torch.tensor(0.5)).item())


def test_class_weights_favour_rare_classes():
    w = class_weights_from_frequencies(torch.tensor([900.0, 90.0, 10.0, 0.0]))
    assert float(w[0]) < float(w[1]) < float(w[2]) < float(w[3])
    assert float(w[3]) == pytest.approx(1 / torch.log(torch.tensor(1.02)).item())
    with pytest.raises(ValueError, match="sum to 0"):
        class_weights_from_frequencies(torch.zeros(3))


def test_lovasz_matches_the_prefix_jaccard_reference_and_has_a_gradient():
    logits, target = _random_case(p=25)
    probs = torch.softmax(logits, -1)
    a = lovasz_softmax(probs, target)
    b = lovasz_softmax_reference(probs, target)
    torch.testing.assert_close(a, b, atol=1e-12, rtol=1e-10)
    (ga,) = torch.autograd.grad(a, logits, retain_graph=True)
    (gb,) = torch.autograd.grad(b, logits)
    torch.testing.assert_close(ga, gb, atol=1e-12, rtol=1e-10)


def test_scal_losses_match_monoscene_references_forward_and_backward():
    logits, target = _random_case()
    for fast, ref in ((sem_scal_loss, sem_scal_loss_reference), (geo_scal_loss, geo_scal_loss_reference)):
        probs = torch.softmax(logits, -1)
        a, b = fast(probs, target), ref(probs, target)
        torch.testing.assert_close(a, b.to(a.dtype), atol=1e-10, rtol=1e-8)
    a = sem_scal_loss(torch.softmax(logits, -1), target)
    b = sem_scal_loss_reference(torch.softmax(logits, -1), target)
    (ga,) = torch.autograd.grad(a, logits)
    (gb,) = torch.autograd.grad(b, logits)
    torch.testing.assert_close(ga, gb, atol=1e-10, rtol=1e-8)


def test_perfect_prediction_gives_zero_lovasz_and_scal_and_small_focal():
    _, target = _random_case(ignore=True)
    valid_target = torch.where(target == 255, torch.zeros_like(target), target)
    probs = _one_hot(valid_target)
    assert float(lovasz_softmax(probs, target)) == pytest.approx(0.0, abs=1e-12)
    assert float(sem_scal_loss(probs, target)) == pytest.approx(0.0, abs=1e-12)
    assert float(geo_scal_loss(probs, target)) == pytest.approx(0.0, abs=1e-12)
    assert float(focal_loss(probs, target)) == pytest.approx(0.0, abs=1e-9)
    wrong = _one_hot((valid_target + 1) % 12)
    assert float(lovasz_softmax(wrong, target)) == pytest.approx(1.0)
    assert float(geo_scal_loss(wrong, target)) > 1.0


def test_ignored_voxels_do_not_change_the_losses():
    logits, target = _random_case(ignore=False)
    probs = torch.softmax(logits, -1).detach()
    flipped = probs.clone()
    target_ignored = target.clone()
    target_ignored[:10] = 255
    flipped[:10] = flipped[:10].flip(-1)  # garbage where the label is unknown
    for fn in (focal_loss, lovasz_softmax, geo_scal_loss, sem_scal_loss):
        torch.testing.assert_close(fn(probs, target_ignored), fn(flipped, target_ignored))


def test_total_loss_restricts_to_the_frustum_and_weights_terms():
    gen = torch.Generator().manual_seed(0)
    probs = torch.softmax(torch.randn(1, 2, 4, 4, 3, 12, generator=gen), -1)
    target = torch.randint(0, 12, (1, 2, 4, 4, 3), generator=gen)
    mask = torch.zeros_like(target, dtype=torch.bool)
    mask[..., :2, :, :] = True
    loss, terms = total_loss(probs, target, mask)
    outside = probs.clone()
    outside[..., 2:, :, :, :] = outside[..., 2:, :, :, :].flip(-1)
    loss_outside, _ = total_loss(outside, target, mask)
    torch.testing.assert_close(loss, loss_outside)
    assert set(terms) == {"focal", "lovasz", "geo_scal", "sem_scal", "depth", "total"}
    torch.testing.assert_close(
        terms["total"], sum(terms[k] for k in ("focal", "lovasz", "geo_scal", "sem_scal"))
    )
    only_focal = LossConfig(lovasz_weight=0, geo_scal_weight=0, sem_scal_weight=0, depth_weight=0)
    torch.testing.assert_close(total_loss(probs, target, mask, only_focal)[0], terms["focal"])
    with pytest.raises(ValueError, match="ids outside"):
        total_loss(probs, torch.full_like(target, 13), None)
    with pytest.raises(ValueError, match="unknown keys"):
        LossConfig.from_dict({"focal_weight": 1.0, "dice_weight": 1.0})


def test_depth_loss_converts_z_depth_to_range():
    K = torch.tensor(CameraIntrinsics.from_hfov(90.0, 16, 16).matrix, dtype=torch.float64).expand(1, 1, 3, 3)
    z = torch.full((1, 1, 16, 16), 2.0, dtype=torch.float64)
    z[..., :4, :4] = 0.0  # no return: ignored
    # The exact range of z = 2 on each quarter-resolution ray: 2 * ||(x, y, 1)||.
    u = (torch.arange(4, dtype=torch.float64) + 0.5 - 2.0) / 2.0
    norm = torch.sqrt(u[None, :] ** 2 + u[:, None] ** 2 + 1.0)
    exact = (2.0 * norm).expand(1, 1, 4, 4).clone()
    assert float(depth_huber_loss(exact, z, K)) == pytest.approx(0.0, abs=1e-12)
    off = exact.clone()
    off[..., 0, 0] += 5.0  # the invalid cell: does not count
    assert float(depth_huber_loss(off, z, K)) == pytest.approx(0.0, abs=1e-12)
    z_as_range = torch.full(
        (1, 1, 4, 4), 2.0, dtype=torch.float64
    )  # a z-depth mistaken for range is penalised
    assert float(depth_huber_loss(z_as_range, z, K)) > 0.01


def test_log_l1_depth_loss_matches_the_loop_reference_forward_and_backward():
    gen = torch.Generator().manual_seed(3)
    K = torch.tensor(CameraIntrinsics.from_hfov(80.0, 16, 16).matrix, dtype=torch.float64).expand(2, 2, 3, 3)
    z = 0.5 + 4 * torch.rand(2, 2, 16, 16, generator=gen, dtype=torch.float64)
    z[torch.rand(z.shape, generator=gen) < 0.2] = 0.0
    z[0, 0, :4, :4] = 0.0  # a cell with no return
    pred = (0.02 + 5 * torch.rand(2, 2, 4, 4, generator=gen, dtype=torch.float64)).requires_grad_()
    pred_ref = pred.detach().clone().requires_grad_()
    fast = depth_huber_loss(pred, z, K, form="log_l1")
    slow = depth_log_l1_reference(pred_ref, z, K)
    torch.testing.assert_close(fast, slow, rtol=1e-10, atol=1e-12)
    fast.backward()
    slow.backward()
    torch.testing.assert_close(pred.grad, pred_ref.grad, rtol=1e-10, atol=1e-12)
    # relative: the same 10 % error costs the same at 1 m and at 4 m
    near, far = torch.full((1, 1, 16, 16), 1.0), torch.full((1, 1, 16, 16), 4.0)
    k1 = K[:1, :1].float()
    r_near, _ = downsample_depth_to_range(near[0], k1[0])
    r_far, _ = downsample_depth_to_range(far[0], k1[0])
    a = depth_huber_loss(1.1 * r_near[None, :, 0], near, k1, form="log_l1")
    b = depth_huber_loss(1.1 * r_far[None, :, 0], far, k1, form="log_l1")
    assert float(a) == pytest.approx(float(b), rel=1e-5) and float(a) == pytest.approx(0.0953, abs=1e-3)


def test_depth_loss_form_is_checked():
    with pytest.raises(ValueError, match="depth_loss must be one of"):
        LossConfig(depth_loss="l2")
    with pytest.raises(ValueError, match="form must be one of"):
        depth_huber_loss(
            torch.ones(1, 1, 2, 2), torch.ones(1, 1, 8, 8), torch.eye(3).expand(1, 1, 3, 3), form="l2"
        )
