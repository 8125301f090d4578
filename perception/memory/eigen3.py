"""Closed-form eigendecomposition of many symmetric 3 x 3 matrices (the memory's covariances).

The memory turns every fused or merged covariance back into scales and a rotation (sec:online);
``torch.linalg.eigh`` solves each 3 x 3 matrix by a LAPACK call (~2 us apiece on this CPU, 40 ms
for a frame's 20k fusions), while the characteristic cubic has a closed form:

1. eigenvalues by the trigonometric solution (Smith 1961): with ``m = tr(A) / 3``,
   ``p = sqrt(tr((A - m I)^2) / 6)`` and ``r = det((A - m I) / p) / 2``, they are
   ``m + 2 p cos(acos(r) / 3 + 2 pi k / 3)``;
2. the eigenvectors of the largest and smallest eigenvalue as the longest cross product of two rows
   of ``A - lambda I`` (those rows span the plane orthogonal to the eigenvector), the middle one as
   their cross product.

Where two eigenvalues are closer than ``1e-3 p`` the cross products lose their digits; those
matrices (and the isotropic ones, ``p`` ~ 0) go to ``torch.linalg.eigh``, the reference twin, so
the result is always an orthonormal eigenbasis. Computed in float64, returned in the input dtype.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

_GAP = 1e-3  # relative eigenvalue gap below which the closed form hands over to eigh


def _longest_cross(rows: Tensor) -> tuple[Tensor, Tensor]:  # [N, 3, 3] -> ([N, 3] unit, [N] length)
    """The longest of the three pairwise cross products of the rows, normalised, and its length."""
    c = torch.stack(
        [
            torch.linalg.cross(rows[:, 0], rows[:, 1]),
            torch.linalg.cross(rows[:, 0], rows[:, 2]),
            torch.linalg.cross(rows[:, 1], rows[:, 2]),
        ],
        dim=1,
    )  # [N, 3, 3]
    norms = c.norm(dim=-1)
    best = norms.argmax(dim=1)
    vec = c[torch.arange(c.shape[0]), best]
    length = norms.gather(1, best[:, None]).squeeze(1)
    return vec / length.clamp_min(1e-300).unsqueeze(-1), length


def symmetric_eigh3(a: Tensor) -> tuple[Tensor, Tensor]:  # [N, 3, 3] -> ([N, 3] ascending, [N, 3, 3])
    """Eigenvalues (ascending) and eigenvectors (columns) of symmetric ``[N, 3, 3]`` matrices, like eigh."""
    if a.dim() != 3 or a.shape[-2:] != (3, 3):
        raise ValueError(f"symmetric_eigh3 expects [N, 3, 3] matrices, got {list(a.shape)}")
    dtype = a.dtype
    A = 0.5 * (a + a.transpose(-1, -2)).double()
    eye = torch.eye(3, dtype=A.dtype, device=A.device)
    m = A.diagonal(dim1=-2, dim2=-1).sum(-1) / 3.0
    B = A - m[:, None, None] * eye
    p = (B.square().sum((-1, -2)) / 6.0).sqrt()
    safe_p = p.clamp_min(1e-300)
    r = (torch.linalg.det(B / safe_p[:, None, None]) / 2.0).clamp(-1.0, 1.0)
    phi = torch.acos(r) / 3.0
    high = m + 2.0 * p * torch.cos(phi)
    low = m + 2.0 * p * torch.cos(phi + 2.0 * math.pi / 3.0)
    mid = 3.0 * m - high - low
    evals = torch.stack([low, mid, high], dim=-1)
    v_high, _ = _longest_cross(A - high[:, None, None] * eye)
    v_low, _ = _longest_cross(A - low[:, None, None] * eye)
    v_low = v_low - (v_low * v_high).sum(-1, keepdim=True) * v_high  # orthogonal to rounding
    v_low = v_low / v_low.norm(dim=-1, keepdim=True).clamp_min(1e-300)
    v_mid = torch.linalg.cross(v_high, v_low)
    evecs = torch.stack([v_low, v_mid, v_high], dim=-1)
    scale = torch.maximum(p, m.abs()).clamp_min(1e-300)
    gap = torch.minimum(high - mid, mid - low) / scale
    hard = (gap < _GAP) | ~torch.isfinite(evecs).all((-1, -2)) | (p <= 1e-12 * scale)
    if bool(hard.any()):
        idx = torch.nonzero(hard).squeeze(-1)
        ev, vec = torch.linalg.eigh(A[idx])
        evals[idx], evecs[idx] = ev, vec
    return evals.to(dtype), evecs.to(dtype)
