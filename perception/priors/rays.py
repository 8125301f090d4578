"""Camera rays and Plücker coordinates as batched torch tensors (paper sec:ray and sec:ccmif).

Conventions (docs/architecture.md): OpenCV camera frame, intrinsics in pixels with the pixel (u, v) centred at
(u + 0.5, v + 0.5). A feature map at ``1 / factor`` of the image resolution sees the same camera
with every intrinsic scaled by ``1 / factor`` (``CameraIntrinsics.scaled``), so its pixel centres
are the centres of the ``factor x factor`` image blocks.
"""

from __future__ import annotations

import torch
from torch import Tensor


def scale_intrinsics(intrinsics: Tensor, factor: float) -> Tensor:  # [..., 3, 3] -> [..., 3, 3]
    """Intrinsics of the same camera at ``factor`` times the resolution (fx, fy, cx, cy all scaled)."""
    K = intrinsics.clone()
    K[..., :2, :] = K[..., :2, :] * factor
    return K


def camera_rays(
    intrinsics: Tensor,  # [..., 3, 3] pixels, at the resolution (height, width)
    height: int,
    width: int,
    normalize: bool = True,
) -> Tensor:  # -> [..., height, width, 3] camera frame
    """Rays through every pixel centre, camera frame.

    ``x = (u + 0.5 - cx) / fx``, ``y = (v + 0.5 - cy) / fy``, ``r = [x, y, 1] / ||[x, y, 1]||`` (sec:ray).

    Args:
        intrinsics: Intrinsics matrices for a ``height x width`` image.
        height: Rows of the pixel grid.
        width: Columns of the pixel grid.
        normalize: Unit rays (the paper's r) when True, else rays with z = 1.
    """
    dev, dt = intrinsics.device, intrinsics.dtype
    u = torch.arange(width, device=dev, dtype=dt) + 0.5
    v = torch.arange(height, device=dev, dtype=dt) + 0.5
    fx, fy = intrinsics[..., 0, 0, None, None], intrinsics[..., 1, 1, None, None]
    cx, cy = intrinsics[..., 0, 2, None, None], intrinsics[..., 1, 2, None, None]
    x = (u[None, :] - cx) / fx  # [..., 1, W] broadcast with v below
    y = (v[:, None] - cy) / fy  # [..., H, 1]
    x, y = torch.broadcast_tensors(x, y)
    rays = torch.stack([x, y, torch.ones_like(x)], dim=-1)
    if normalize:
        rays = rays / rays.norm(dim=-1, keepdim=True)
    return rays


def plucker_rays(
    rays_cam: Tensor,  # [..., H, W, 3] unit rays, camera frame
    cam_to_world: Tensor,  # [..., 4, 4] OpenCV camera to world
) -> Tensor:  # -> [..., H, W, 6] world frame
    """Plücker coordinates ``[r, o x r]`` of each ray in the world frame (sec:ccmif)."""
    R = cam_to_world[..., None, None, :3, :3]
    o = cam_to_world[..., None, None, :3, 3]
    r_world = (R @ rays_cam.unsqueeze(-1)).squeeze(-1)
    moment = torch.cross(o.expand_as(r_world), r_world, dim=-1)
    return torch.cat([r_world, moment], dim=-1)
