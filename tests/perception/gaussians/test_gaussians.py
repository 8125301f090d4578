"""Tests for the Gaussians container and the quaternion helpers."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from perception.gaussians import (
    Gaussians,
    align_signs,
    normalize,
    quat_multiply,
    quat_to_rotmat,
    rotmat_to_quat,
)

DT = torch.float64


def random_gaussians(n: int, seed: int = 0, dtype: torch.dtype = DT) -> Gaussians:
    gen = torch.Generator().manual_seed(seed)
    return Gaussians(
        means=torch.randn(n, 3, generator=gen, dtype=dtype),
        scales=0.02 + 0.08 * torch.rand(n, 3, generator=gen, dtype=dtype),
        rotations=normalize(torch.randn(n, 4, generator=gen, dtype=dtype)),
        opacities=torch.rand(n, generator=gen, dtype=dtype),
        semantics=torch.randn(n, 11, generator=gen, dtype=dtype),
    )


def rigid(yaw: float, axis_tilt: float, t: tuple[float, float, float]) -> torch.Tensor:
    c, s = math.cos(yaw), math.sin(yaw)
    Rz = torch.tensor([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=DT)
    c, s = math.cos(axis_tilt), math.sin(axis_tilt)
    Rx = torch.tensor([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=DT)
    T = torch.eye(4, dtype=DT)
    T[:3, :3], T[:3, 3] = Rz @ Rx, torch.tensor(t, dtype=DT)
    return T


# --- quaternions -------------------------------------------------------------------------------
def test_quaternion_matrix_round_trip_and_orthonormality():
    q = normalize(torch.randn(500, 4, generator=torch.Generator().manual_seed(1), dtype=DT))
    R = quat_to_rotmat(q)
    torch.testing.assert_close(R @ R.transpose(-1, -2), torch.eye(3, dtype=DT).expand(500, 3, 3))
    torch.testing.assert_close(torch.linalg.det(R), torch.ones(500, dtype=DT))
    q2 = rotmat_to_quat(R)
    torch.testing.assert_close(align_signs(q2, q), q)  # same rotation up to sign
    assert (q2[:, 0] >= 0).all()


def test_quaternion_known_rotation_and_product():
    half = math.sqrt(0.5)
    qz90 = torch.tensor([half, 0.0, 0.0, half], dtype=DT)  # 90 degrees about +z
    torch.testing.assert_close(
        quat_to_rotmat(qz90) @ torch.tensor([1.0, 0, 0], dtype=DT), torch.tensor([0.0, 1, 0], dtype=DT)
    )
    a, b = normalize(torch.randn(2, 10, 4, dtype=DT))
    torch.testing.assert_close(quat_to_rotmat(quat_multiply(a, b)), quat_to_rotmat(a) @ quat_to_rotmat(b))


def test_align_signs_flips_only_opposite_hemisphere():
    ref = torch.tensor([[1.0, 0, 0, 0], [1.0, 0, 0, 0]], dtype=DT)
    q = torch.tensor([[-0.9, 0.1, 0, 0], [0.9, 0.1, 0, 0]], dtype=DT)
    out = align_signs(q, ref)
    torch.testing.assert_close(out, torch.tensor([[0.9, -0.1, 0, 0], [0.9, 0.1, 0, 0]], dtype=DT))


# --- container ---------------------------------------------------------------------------------
def test_validate_names_the_bad_field():
    g = random_gaussians(4)
    g.validate()
    bad = Gaussians(g.means, g.scales, g.rotations, g.opacities, g.semantics[:, :10])
    with pytest.raises(ValueError, match="semantics"):
        bad.validate()
    bad = Gaussians(g.means, g.scales.float(), g.rotations, g.opacities, g.semantics)
    with pytest.raises(ValueError, match="scales"):
        bad.validate()


def test_len_index_mask_cat_empty_and_to():
    g = random_gaussians(6)
    assert len(g) == 6
    mask = torch.tensor([True, False, True, False, False, True])
    sub = g[mask]
    assert len(sub) == 3
    torch.testing.assert_close(sub.means, g.means[mask])
    assert len(g[2]) == 1 and len(g[-1]) == 1
    torch.testing.assert_close(g[-1].opacities, g.opacities[-1:])
    both = Gaussians.cat([g, sub])
    assert len(both) == 9
    torch.testing.assert_close(both.semantics[6:], sub.semantics)
    empty = Gaussians.empty(dtype=DT)
    assert len(empty) == 0
    empty.validate()
    assert len(Gaussians.cat([empty, g])) == 6
    assert g.to(torch.float32).dtype == torch.float32
    with pytest.raises(ValueError, match="mask"):
        g[torch.tensor([True, False])]
    with pytest.raises(ValueError, match="at least one"):
        Gaussians.cat([])


def test_transform_moves_means_and_covariances_rigidly():
    g = random_gaussians(20, seed=3)
    T = rigid(0.7, 0.4, (1.0, -2.0, 0.5))
    R, t = T[:3, :3], T[:3, 3]
    w = g.transform(T)
    torch.testing.assert_close(w.means, g.means @ R.T + t)
    torch.testing.assert_close(w.covariances(), R @ g.covariances() @ R.T)
    torch.testing.assert_close(w.rotations.norm(dim=-1), torch.ones(20, dtype=DT))
    back = w.transform(torch.linalg.inv(T))
    torch.testing.assert_close(back.means, g.means)
    torch.testing.assert_close(back.covariances(), g.covariances())
    torch.testing.assert_close(w.scales, g.scales)  # scales, opacity, semantics are frame-free
    with pytest.raises(ValueError, match="rotation"):
        g.transform(torch.diag(torch.tensor([2.0, 1, 1, 1], dtype=DT)))
    w_np = g.transform(np.asarray(T))
    torch.testing.assert_close(w_np.means, w.means)


def test_covariance_is_r_s2_rt():
    g = random_gaussians(5, seed=4)
    R = quat_to_rotmat(g.rotations)
    expected = R @ torch.diag_embed(g.scales**2) @ R.transpose(-1, -2)
    torch.testing.assert_close(g.covariances(), expected)
    evals = torch.linalg.eigvalsh(g.covariances())
    torch.testing.assert_close(evals, torch.sort(g.scales**2, dim=-1).values)


def test_prune_removes_only_low_opacity():
    g = random_gaussians(200, seed=5)
    g.opacities[51:] = 0.02 + 0.98 * g.opacities[51:]
    g.opacities[:50] = torch.linspace(0.0, 0.0099, 50, dtype=DT)
    g.opacities[50] = 0.01  # exactly tau is kept (the paper discards a < tau)
    kept = g.prune()
    assert len(kept) == 150
    assert (kept.opacities >= 0.01).all()
    torch.testing.assert_close(kept.means, g.means[50:])
    assert len(g.prune(tau=0.5)) == int((g.opacities >= 0.5).sum())


def test_semantic_probs_and_confidence():
    g = random_gaussians(10, seed=6)
    p = g.semantic_probs()
    torch.testing.assert_close(p.sum(-1), torch.ones(10, dtype=DT))
    torch.testing.assert_close(g.confidence(), p.max(-1).values)
