"""The column floor contact: attention against a loop (forward, backward), masks, closed start, warm start."""

from __future__ import annotations

import pytest
import torch

from perception.models import GPOccModel, preset
from perception.priors import MonoDepthPrior
from perception.priors.floor_contact import ColumnFloorContact, column_attention, column_contact_reference
from perception.priors.mono_depth import floor_distance, ray_up
from perception.priors.rays import camera_rays, scale_intrinsics
from perception.training.config import OccupancyTrainConfig
from perception.training.steps import PriorStep
from tests.perception.priors.test_mono_depth import _K, TINY_DEPTH, _pitched
from tests.perception.tiny_model import TINY_MODEL


def _inputs(seed: int, b: int = 2, h: int = 6, w: int = 4) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    logits = torch.randn(b, w, h, h, generator=g, dtype=torch.float64)
    floor = (0.5 + 5 * torch.rand(b, h, w, generator=g, dtype=torch.float64)).requires_grad_(False)
    usable = torch.rand(b, h, w, generator=g) < 0.6
    usable[0, :, 0] = False  # a column that never meets the floor
    return logits, floor, usable


def test_attention_matches_the_loop_forward_and_backward() -> None:
    logits, floor, usable = _inputs(0)
    logits.requires_grad_(True)
    floor.requires_grad_(True)
    got, defined = column_attention(logits, floor, usable)
    want = column_contact_reference(logits, floor, usable)
    assert torch.equal(defined, ~torch.isnan(want))
    torch.testing.assert_close(got[defined], want[defined], rtol=1e-10, atol=1e-10)
    weights = torch.randn(want.shape, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    g_logits, g_floor = torch.autograd.grad((got[defined] * weights[defined]).sum(), (logits, floor))
    r_logits, r_floor = torch.autograd.grad((want[defined] * weights[defined]).sum(), (logits, floor))
    torch.testing.assert_close(g_logits, r_logits, rtol=1e-9, atol=1e-10)
    torch.testing.assert_close(g_floor, r_floor, rtol=1e-9, atol=1e-10)
    assert not got.isnan().any()  # cells with nothing below are defined False, not NaN


def test_a_cell_reads_only_usable_rows_at_or_below_it() -> None:
    logits, floor, usable = _inputs(2)
    base, _ = column_attention(logits, floor, usable)
    changed = floor.clone()
    changed[:, :3] += 10.0  # the top three rows' floor distances
    changed[~usable] += 10.0  # and every unusable cell's
    after, defined = column_attention(logits, changed, usable)
    below = defined.clone()
    below[:, :3] = False  # rows 3.. see only rows 3.., which kept their usable distances
    torch.testing.assert_close(after[below], base[below])
    assert not torch.allclose(after[:, :3][defined[:, :3]], base[:, :3][defined[:, :3]])


def test_one_row_gives_its_floor_distance_and_two_rows_their_harmonic_mean() -> None:
    h = 4
    floor = torch.tensor([1.0, 2.0, 3.0, 4.0]).view(1, h, 1)
    usable = torch.ones(1, h, 1, dtype=torch.bool)
    logits = torch.full((1, 1, h, h), -1e4)
    logits[0, 0, 0, 2] = 0.0  # row 0 reads row 2 alone
    logits[0, 0, 1, 2] = logits[0, 0, 1, 3] = 0.0  # row 1 reads rows 2 and 3 equally
    contact, _ = column_attention(logits, floor, usable)
    assert float(contact[0, 0, 0]) == pytest.approx(3.0)
    # on the floor the inverse distance is linear in the row: the foot halfway between them
    assert float(contact[0, 1, 0]) == pytest.approx(1.0 / (0.5 / 3.0 + 0.5 / 4.0))


def test_the_module_starts_closed_and_opens_by_its_alpha() -> None:
    torch.manual_seed(0)
    module = ColumnFloorContact(channels=8, rows=16)
    features = torch.randn(2, 8, 5, 3)
    rho_net = 1 + torch.rand(2, 1, 5, 3)
    floor, usable = 1 + 3 * torch.rand(2, 5, 3), torch.rand(2, 5, 3) < 0.7
    rho, contact = module(features, rho_net, floor, usable)
    assert torch.equal(rho, rho_net) and contact.shape == rho_net.shape
    (rho.sum() + contact.sum()).backward()
    assert module.alpha.grad is not None and float(module.alpha.grad.abs()) > 0
    assert module.query.weight.grad is not None  # the contact's own loss trains the attention
    with torch.no_grad():
        module.alpha.fill_(1.0)
    rho, contact = module(features, rho_net, floor, usable)
    gate = torch.sigmoid(module.gate(module.context(features)))
    torch.testing.assert_close(rho, rho_net + gate * (contact - rho_net))
    with pytest.raises(ValueError, match="built for at most 16"):
        module(
            torch.randn(1, 8, 17, 2),
            torch.ones(1, 1, 17, 2),
            torch.ones(1, 17, 2),
            torch.ones(1, 17, 2).bool(),
        )


def test_floor_distance_is_where_the_ray_meets_the_floor() -> None:
    k, c2w = _K(1, 16, 16), _pitched(1, -20.0)  # 1.5 m up, looking 20 deg down
    rays = camera_rays(scale_intrinsics(k, 0.25), 4, 4)
    up = ray_up(rays, c2w)
    dist, meets = floor_distance(up, c2w[:, 2, 3], d_max=6.0)
    for v in range(4):
        for u in range(4):
            r_world = c2w[0, :3, :3] @ rays[0, v, u]
            if float(r_world[2]) < -1e-3 and 1.5 / -float(r_world[2]) * float(r_world[:2].norm()) < 6.0:
                t = 1.5 / -float(r_world[2])  # ray length to z = 0
                assert bool(meets[0, v, u])
                assert float(dist[0, v, u]) == pytest.approx(t * float(r_world[:2].norm()), rel=1e-5)
            else:
                assert not bool(meets[0, v, u]) and float(dist[0, v, u]) == 6.0


def test_prior_with_the_contact_warm_starts_exactly_and_stage_0_trains_both_ranges() -> None:
    torch.manual_seed(0)
    source = GPOccModel(preset("gpocc", prior="mono_depth", mono_depth_widths=TINY_DEPTH, **TINY_MODEL))
    target = GPOccModel(
        preset(
            "gpocc",
            prior="mono_depth",
            mono_depth_widths=TINY_DEPTH,
            mono_depth_floor_contact=True,
            **TINY_MODEL,
        )
    )
    assert isinstance(target.prior, MonoDepthPrior) and target.prior.floor_contact is not None
    assert target.warm_start(source.state_dict()) == ["prior.floor_contact"]
    images, k, c2w = torch.rand(2, 3, 32, 32), _K(2, 32, 32), _pitched(2, -25.0)
    with torch.no_grad():
        a = source.prior.eval()(images, k, cam_to_world=c2w)
        b = target.prior.eval()(images, k, cam_to_world=c2w)
    assert a.auxiliary_depth is None and b.auxiliary_depth is not None
    torch.testing.assert_close(b.predicted_depth, a.predicted_depth, rtol=0, atol=0)
    partial = {**source.state_dict(), "prior.floor_contact.alpha": torch.zeros(())}
    with pytest.raises(ValueError, match=r"only part of prior\.floor_contact"):
        target.warm_start(partial)
    step = PriorStep(target.train(), OccupancyTrainConfig(data_dir=".", out_dir=".").loss)
    batch = {
        "images": images[None],
        "intrinsics": k[None],
        "cam_to_world": c2w[None],
        "depth": 1 + 3 * torch.rand(1, 2, 32, 32),
    }
    loss, stats = step(batch)
    assert set(stats) == {"total", "depth", "auxiliary_depth"}
    torch.testing.assert_close(loss, stats["depth"] + stats["auxiliary_depth"])
    loss.backward()
    assert target.prior.floor_contact.key.weight.grad is not None
    assert target.prior.floor_contact.alpha.grad is not None


def test_config_rejects_the_contact_without_the_mono_depth_prior() -> None:
    with pytest.raises(ValueError, match="mono_depth_floor_contact needs prior='mono_depth'"):
        preset("gpocc", prior="builtin", mono_depth_floor_contact=True)
