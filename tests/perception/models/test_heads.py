from __future__ import annotations

import torch

from perception.models.heads import AnchorMLP, GaussianHead, OffsetHead
from perception.models.ray_sampling import RaySampler


def test_broadcast_first_layer_equals_the_mlp_on_materialised_queries():
    torch.manual_seed(0)
    sampler = RaySampler(channels=8, num_anchors=5, hidden=8, ray_extent_max=1.0)
    mlp = AnchorMLP(8, 16, 4).double()
    feats = torch.randn(2, 3, 4, 8, dtype=torch.float64, requires_grad=True)
    emb = sampler.embedding.detach().double().requires_grad_(True)
    fast = mlp(feats, emb)
    queries = feats.unsqueeze(-2) + emb  # RaySampler.queries
    ref = mlp.forward_queries(queries)
    torch.testing.assert_close(fast, ref, atol=1e-12, rtol=1e-12)
    g_fast = torch.autograd.grad(fast.square().sum(), (feats, emb))
    g_ref = torch.autograd.grad(ref.square().sum(), (feats, emb))
    for a, b in zip(g_fast, g_ref, strict=True):
        torch.testing.assert_close(a, b, atol=1e-12, rtol=1e-12)
    torch.testing.assert_close(sampler.queries(feats.float()), queries.float())


def test_head_activations_respect_their_bounds():
    torch.manual_seed(0)
    feats, emb = 50 * torch.randn(64, 8), 50 * torch.randn(4, 8)  # saturate the activations
    with torch.no_grad():
        attrs = GaussianHead(8, 16, scale_min=0.01, scale_range=0.07)(feats, emb)
        off = OffsetHead(8, 16, max_offset=0.2)(feats, emb)
    assert attrs.scales.shape == (64, 4, 3) and attrs.semantics.shape == (64, 4, 11)
    assert float(attrs.scales.min()) >= 0.01 - 1e-7 and float(attrs.scales.max()) <= 0.08 + 1e-7
    torch.testing.assert_close(attrs.rotations.norm(dim=-1), torch.ones(64, 4))
    assert float(attrs.opacities.min()) >= 0 and float(attrs.opacities.max()) <= 1
    assert off.shape == (64, 4, 3) and float(off.abs().max()) <= 0.2


def test_ray_extent_is_bounded_and_anchors_are_evenly_spaced():
    torch.manual_seed(0)
    sampler = RaySampler(channels=8, num_anchors=4, hidden=8, ray_extent_max=0.5)
    depth = torch.full((3, 3), 2.0)
    rays = torch.nn.functional.normalize(torch.randn(3, 3, 3), dim=-1)
    with torch.no_grad():
        anchors, extent = sampler.anchors(depth, rays, 10 * torch.randn(3, 3, 8))
    assert anchors.shape == (3, 3, 4, 3)
    assert float(extent.min()) > 0 and float(extent.max()) < 0.5
    expected = (2.0 + torch.linspace(0, 1, 4) * extent.unsqueeze(-1)).unsqueeze(-1) * rays.unsqueeze(-2)
    torch.testing.assert_close(anchors, expected)
