"""The closed-form 3 x 3 eigendecomposition against torch.linalg.eigh (its reference twin)."""

from __future__ import annotations

import pytest
import torch

from perception.gaussians import normalize
from perception.gaussians.quaternions import quat_to_rotmat
from perception.memory.eigen3 import symmetric_eigh3
from perception.memory.fusion import covariances_to_scales_rotations


def _covariances(n: int, seed: int, dtype: torch.dtype) -> torch.Tensor:  # [n, 3, 3]
    gen = torch.Generator().manual_seed(seed)
    R = quat_to_rotmat(normalize(torch.randn(n, 4, generator=gen, dtype=torch.float64)))
    s = 0.005 + 0.1 * torch.rand(n, 3, generator=gen, dtype=torch.float64)
    s[: n // 8, 1] = s[: n // 8, 0]  # two equal scales
    s[n // 8 : n // 4] = s[n // 8 : n // 4, :1]  # isotropic
    s[n // 4 : n // 3, 2] = s[n // 4 : n // 3, 1] * (1 + 1e-5)  # nearly equal
    s[n // 3 : n // 2, 0] = 1e-5  # almost flat
    return ((R * s.square().unsqueeze(-2)) @ R.transpose(-1, -2)).to(dtype)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_eigenpairs_match_eigh_and_rebuild_the_matrix(dtype):
    a = _covariances(800, seed=0, dtype=dtype)
    evals, evecs = symmetric_eigh3(a)
    ref_evals, _ = torch.linalg.eigh(a.double())
    tol = 1e-12 if dtype == torch.float64 else 1e-7
    scale = a.double().abs().amax((-1, -2), keepdim=True)
    assert evals.dtype == dtype and evecs.dtype == dtype
    torch.testing.assert_close(evals.double(), ref_evals, rtol=0.0, atol=float(scale.max()) * tol * 10)
    v = evecs.double()
    torch.testing.assert_close(
        v.transpose(-1, -2) @ v, torch.eye(3, dtype=torch.float64).expand(800, 3, 3), atol=1e-6, rtol=0
    )
    rebuilt = (v * evals.double().unsqueeze(-2)) @ v.transpose(-1, -2)
    assert ((rebuilt - a.double()).abs() / scale).max() < (1e-10 if dtype == torch.float64 else 1e-5)
    assert (evals[:, 1:] >= evals[:, :-1]).all()  # ascending, as eigh


def test_scales_and_rotations_rebuild_the_covariance():
    a = _covariances(300, seed=1, dtype=torch.float32)
    scales, quats = covariances_to_scales_rotations(a)
    R = quat_to_rotmat(quats.double())
    rebuilt = (R * scales.double().square().unsqueeze(-2)) @ R.transpose(-1, -2)
    assert ((rebuilt - a.double()).abs().amax((-1, -2)) / a.double().abs().amax((-1, -2))).max() < 1e-5
    assert torch.allclose(torch.linalg.det(R), torch.ones(300, dtype=torch.float64), atol=1e-6)


def test_shape_is_checked():
    with pytest.raises(ValueError, match="3, 3"):
        symmetric_eigh3(torch.zeros(4, 2, 2))
