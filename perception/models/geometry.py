"""Geometric features of the anchors' depth, added to F^(1/4): where a surface is, not only how it looks.

The built-in prior's features come from the image alone, also when sensor depth places the
anchors (``perception/priors/sensor_depth.py``). Its semantic head must then tell a chair from a
bed or a sofa by colour, which the scenes do not tie to the class (benchmarks/results/perception.md,
tenth session, "The furniture classes are not told apart"; a grey bed on the foreign set is
labelled wall). The surface the depth describes says much of the class: its height above the
floor (a bed's top near 0.5 m, a table's near 0.75 m, the ceiling at the room's top) and its
orientation (a horizontal top or floor against a vertical wall). This module turns the range
``d`` along each 1/4-resolution ray into five maps,

1. ``z_w``: the world height of the surface point ``x_w = R (d r) + o`` (the world frame has z up
   and the floor at z = 0, docs/architecture.md "Conventions");
2. ``z_w - o_z``: the same relative to the camera (what it is without a known floor);
3. ``n_z``: the world z of the surface normal (1: a floor or a table top, 0: a wall);
4. ``n . (-r)``: the cosine of incidence (grazing views are the less reliable);
5. ``d / 4``: the range itself,

and a small convolution stack maps them to C channels that are added to F^(1/4) before fusion and
the heads. Its last layer starts at zero (:meth:`DepthGeometryEncoder.start_as_identity_`), so a
model warm-started from one without it begins exactly where that model ends. The depth is
detached: these features read the depth, they do not train the prior's depth head.

Normals come from central differences of the world point map (one-sided at the border), the
cross product of the column and row derivatives, oriented towards the camera.
:func:`geometry_inputs_reference` is the per-pixel loop version the tests compare against.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

#: Input maps of the encoder (see the module docstring).
GEOMETRY_CHANNELS: int = 5
_RANGE_SCALE: float = 0.25
_EPS: float = 1e-8


def geometry_inputs(
    depth: Tensor,  # [N, h, w] range along the unit ray, metres
    rays: Tensor,  # [N, h, w, 3] unit rays, camera frame
    cam_to_world: Tensor,  # [N, 4, 4] OpenCV camera to world
) -> Tensor:  # -> [N, 5, h, w]
    """The five input maps of the module docstring, batched."""
    rays_w = (cam_to_world[:, None, None, :3, :3] @ rays.unsqueeze(-1)).squeeze(-1)  # [N, h, w, 3] world
    o = cam_to_world[:, None, None, :3, 3]
    p = depth.unsqueeze(-1) * rays_w + o  # [N, h, w, 3] world: x_w = R (d r) + o
    # Central differences, one-sided at the border (replicate padding halves the step there).
    pad = F.pad(p.permute(0, 3, 1, 2), (1, 1, 1, 1), mode="replicate").permute(0, 2, 3, 1)
    du = pad[:, 1:-1, 2:] - pad[:, 1:-1, :-2]  # [N, h, w, 3] along columns (u)
    dv = pad[:, 2:, 1:-1] - pad[:, :-2, 1:-1]  # [N, h, w, 3] along rows (v)
    n = torch.cross(du, dv, dim=-1)
    n = n / (n.norm(dim=-1, keepdim=True) + _EPS)
    n = torch.where((n * rays_w).sum(-1, keepdim=True) > 0, -n, n)  # towards the camera: o - p = -d r_w
    maps = [
        p[..., 2],
        p[..., 2] - o[..., 2],
        n[..., 2],
        -(n * rays_w).sum(-1),
        depth * _RANGE_SCALE,
    ]
    return torch.stack(maps, dim=1)


def geometry_inputs_reference(depth: Tensor, rays: Tensor, cam_to_world: Tensor) -> Tensor:
    """Per-pixel loop version of :func:`geometry_inputs` (for tests; small inputs only)."""
    n_img, h, w = depth.shape
    out = []
    for i in range(n_img):
        R, o = cam_to_world[i, :3, :3], cam_to_world[i, :3, 3]

        def point(v: int, u: int, i: int = i, R: Tensor = R, o: Tensor = o) -> Tensor:
            v, u = min(max(v, 0), h - 1), min(max(u, 0), w - 1)
            return R @ (depth[i, v, u] * rays[i, v, u]) + o

        rows = []
        for v in range(h):
            cols = []
            for u in range(w):
                x = point(v, u)
                du = point(v, u + 1) - point(v, u - 1)
                dv = point(v + 1, u) - point(v - 1, u)
                n = torch.linalg.cross(du, dv)
                n = n / (n.norm() + _EPS)
                if torch.dot(n, o - x) < 0:
                    n = -n
                r_w = R @ rays[i, v, u]
                cols.append(
                    torch.stack([x[2], x[2] - o[2], n[2], -torch.dot(n, r_w), depth[i, v, u] * _RANGE_SCALE])
                )
            rows.append(torch.stack(cols, dim=-1))  # [5, w]
        out.append(torch.stack(rows, dim=-2))  # [5, h, w]
    return torch.stack(out)


class DepthGeometryEncoder(nn.Module):
    """The five geometry maps -> ``[N, C, h, w]`` features, added to F^(1/4) (module docstring).

    Args:
        channels: C of F^(1/4).
        hidden: Width of the two hidden 3 x 3 convolutions (the second dilated by 2, so a feature
            sees 9 x 9 cells of 1/4 resolution: the extent of a chair at 2 m for 128 px).
    """

    def __init__(self, channels: int, hidden: int = 32) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(GEOMETRY_CHANNELS, hidden, 3, padding=1),
            nn.GELU(),
            nn.Conv2d(hidden, hidden, 3, padding=2, dilation=2),
            nn.GELU(),
            nn.Conv2d(hidden, channels, 1),
        )
        self.start_as_identity_()

    @torch.no_grad()
    def start_as_identity_(self) -> None:
        """Zero the last layer: the features added are exactly 0 (the model without this module)."""
        self.net[-1].weight.zero_()
        self.net[-1].bias.zero_()

    def forward(
        self,
        depth: Tensor,  # [N, h, w] range along the unit ray, metres (detached here)
        rays: Tensor,  # [N, h, w, 3] unit rays, camera frame
        cam_to_world: Tensor,  # [N, 4, 4] OpenCV camera to world
    ) -> Tensor:  # -> [N, C, h, w]
        return self.net(geometry_inputs(depth.detach(), rays, cam_to_world.to(depth.dtype)))
