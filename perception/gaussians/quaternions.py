"""Unit quaternions in (w, x, y, z) order and their rotation matrices.

All functions are batched over leading dimensions and differentiable (plain torch ops). A
quaternion ``q`` and ``-q`` are the same rotation; :func:`align_signs` picks one representative
so that averaging quaternions (the memory fusion of sec:online) is meaningful.
"""

from __future__ import annotations

import torch
from torch import Tensor


def normalize(q: Tensor, eps: float = 1e-12) -> Tensor:  # [..., 4] -> [..., 4] unit
    """Scale quaternions to unit length (a zero quaternion becomes the identity (1, 0, 0, 0))."""
    norm = q.norm(dim=-1, keepdim=True)
    identity = torch.zeros_like(q)
    identity[..., 0] = 1.0
    return torch.where(norm > eps, q / norm.clamp_min(eps), identity)


def quat_to_rotmat(q: Tensor) -> Tensor:  # [..., 4] (w, x, y, z) -> [..., 3, 3]
    """Rotation matrices of (not necessarily unit) quaternions; the input is normalised first."""
    q = normalize(q)
    w, x, y, z = q.unbind(-1)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    rows = [
        1 - 2 * (yy + zz),
        2 * (xy - wz),
        2 * (xz + wy),
        2 * (xy + wz),
        1 - 2 * (xx + zz),
        2 * (yz - wx),
        2 * (xz - wy),
        2 * (yz + wx),
        1 - 2 * (xx + yy),
    ]
    return torch.stack(rows, dim=-1).reshape(*q.shape[:-1], 3, 3)


def rotmat_to_quat(R: Tensor) -> Tensor:  # [..., 3, 3] -> [..., 4] unit (w, x, y, z), w >= 0
    """Quaternions of rotation matrices (Shepperd's method: the numerically largest component first)."""
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"rotmat_to_quat expects [..., 3, 3], got {tuple(R.shape)}")
    batch = R.shape[:-2]
    m = R.reshape(-1, 3, 3)
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    trace = m00 + m11 + m22
    # Four candidate (unnormalised) quaternions, each well conditioned when its pivot is large.
    cands = torch.stack(
        [
            torch.stack(
                [1 + trace, m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]], -1
            ),
            torch.stack(
                [
                    m[:, 2, 1] - m[:, 1, 2],
                    1 + m00 - m11 - m22,
                    m[:, 0, 1] + m[:, 1, 0],
                    m[:, 0, 2] + m[:, 2, 0],
                ],
                -1,
            ),
            torch.stack(
                [
                    m[:, 0, 2] - m[:, 2, 0],
                    m[:, 0, 1] + m[:, 1, 0],
                    1 - m00 + m11 - m22,
                    m[:, 1, 2] + m[:, 2, 1],
                ],
                -1,
            ),
            torch.stack(
                [
                    m[:, 1, 0] - m[:, 0, 1],
                    m[:, 0, 2] + m[:, 2, 0],
                    m[:, 1, 2] + m[:, 2, 1],
                    1 - m00 - m11 + m22,
                ],
                -1,
            ),
        ],
        dim=1,
    )  # [B, 4 candidates, 4]
    pivots = torch.stack([trace, m00, m11, m22], dim=-1)
    best = pivots.argmax(dim=-1)
    q = cands[torch.arange(m.shape[0], device=R.device), best]
    q = normalize(q)
    q = torch.where(q[:, :1] < 0, -q, q)
    return q.reshape(*batch, 4)


def quat_multiply(a: Tensor, b: Tensor) -> Tensor:  # [..., 4], [..., 4] -> [..., 4]
    """Hamilton product ``a * b`` (the rotation ``b`` followed by ``a``)."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dim=-1,
    )


def align_signs(q: Tensor, reference: Tensor) -> Tensor:  # [..., 4], [..., 4] -> [..., 4]
    """Flip each ``q`` to the hemisphere of ``reference`` (q and -q are the same rotation)."""
    dot = (q * reference).sum(dim=-1, keepdim=True)
    return torch.where(dot < 0, -q, q)
