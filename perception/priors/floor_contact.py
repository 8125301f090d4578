"""Column floor contact: a surface's horizontal distance read off the floor where it stands.

The world has z up and the floor at z = 0 (``docs/architecture.md``), and the camera's height and
gravity direction are known (``perception/priors/mono_depth.py``). So every image cell whose ray
goes down has an exact *floor distance* ``z_c sqrt(1 - u^2) / -u``: the horizontal distance at
which its ray meets the floor plane. A cell that shows the floor has that distance; a vertical
surface (a wall, the side of a cupboard: most of a room) has the floor distance of its foot, the
floor cell just below it in the same image column when the foot is visible. The depth network of
the twenty-first session gets the floor distance as an input channel and still misses the floor
itself by 0.11 m on val (``benchmarks/results/perception.md``, twenty-third session): a
convolution has to *reproduce* a metric value it could *copy*.

:class:`ColumnFloorContact` lets it copy. Every cell attends over the cells at or below it in its
column (attention logits from the depth network's last features, plus a learned bias per row
offset); the contact distance is the attention-weighted floor distance, averaged as an *inverse*
distance, which is linear in the image row on the floor, so weights split between two rows
interpolate the foot between them. A gate per cell mixes it with the network's own distance:
``rho = rho_net + alpha sigmoid(g) (rho_contact - rho_net)``, with the scalar ``alpha`` starting
at 0, so a model warm-started from one without this module begins exactly where that one ends.
Our addition, not the paper's. :func:`column_contact_reference` is the per-cell loop it is tested
against.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from perception.priors.builtin import ConvNormAct


def column_attention(
    logits: Tensor,  # [B, w, h, h] cell (row i) to cell (row j) of the same column
    floor: Tensor,  # [B, h, w] floor distance, metres
    usable: Tensor,  # [B, h, w] bool, the cell's ray meets the floor within d_max
) -> tuple[Tensor, Tensor]:  # -> ([B, h, w] contact distance, metres; [B, h, w] bool, defined)
    """Softmax over rows j >= i of each column that meet the floor; the weighted inverse floor distance, inverted."""
    h = logits.shape[-1]
    rows = torch.arange(h, device=logits.device)
    below = rows.view(1, h) >= rows.view(h, 1)  # [i, j]: row j is at or below row i
    allowed = below.view(1, 1, h, h) & usable.permute(0, 2, 1).unsqueeze(2)  # [B, w, h, h]
    defined = allowed.any(-1)  # [B, w, h]
    attn = torch.softmax(logits.masked_fill(~allowed, float("-inf")), dim=-1)
    attn = torch.where(defined.unsqueeze(-1), attn, torch.zeros_like(attn))  # rows with nothing below: no NaN
    inverse = 1.0 / floor.permute(0, 2, 1).clamp(min=1e-3)  # [B, w, h] metres^-1, indexed by row j
    contact_inverse = (attn * inverse.unsqueeze(2)).sum(-1)  # [B, w, h]
    contact = 1.0 / contact_inverse.clamp(min=1e-6)
    return contact.permute(0, 2, 1), defined.permute(0, 2, 1)


class ColumnFloorContact(nn.Module):
    """Gated column attention to the floor: ``(features, rho_net, floor) -> (rho, rho_contact)``.

    Args:
        channels: Channels of the depth network's last feature map.
        rows: Rows of that map (the learned bias has one value per row offset ``j - i`` in ``[0, rows)``).
        key_dim: Channels of the attention's queries and keys.
    """

    def __init__(self, channels: int, rows: int, key_dim: int = 16) -> None:
        super().__init__()
        self.rows = int(rows)
        self.key_dim = int(key_dim)
        self.context = ConvNormAct(channels, channels)  # 3 x 3: a key sees the rows above and below it
        self.query = nn.Conv2d(channels, key_dim, 1)
        self.key = nn.Conv2d(channels, key_dim, 1)
        self.offset_bias = nn.Parameter(torch.zeros(rows))  # by j - i
        self.gate = nn.Conv2d(channels, 1, 1)
        self.alpha = nn.Parameter(torch.zeros(()))  # 0: exactly the network's own distance at the start

    def logits(self, context: Tensor) -> Tensor:  # [B, C, h, w] -> [B, w, h, h]
        """Attention logits of every cell (row i) to every cell (row j) of its column, from the context features."""
        h = context.shape[-2]
        if h > self.rows:
            raise ValueError(f"ColumnFloorContact: {h} rows, built for at most {self.rows}")
        q = self.query(context).permute(0, 3, 2, 1)  # [B, w, h, k]
        k = self.key(context).permute(0, 3, 2, 1)
        rows = torch.arange(h, device=context.device)
        offset = (rows.view(1, h) - rows.view(h, 1)).clamp(min=0)  # [i, j] -> j - i (0 above the cell)
        return q @ k.transpose(-1, -2) / math.sqrt(self.key_dim) + self.offset_bias[offset]

    def forward(
        self,
        features: Tensor,  # [B, C, h, w] the depth network's last features
        rho_net: Tensor,  # [B, 1, h, w] the network's horizontal distance, metres
        floor: Tensor,  # [B, h, w] floor distance of each cell, metres (mono_depth.floor_distance)
        usable: Tensor,  # [B, h, w] bool, the cell's ray meets the floor
    ) -> tuple[Tensor, Tensor]:  # -> ([B, 1, h, w] mixed distance, [B, 1, h, w] contact distance)
        context = self.context(features)
        contact, defined = column_attention(self.logits(context), floor, usable)
        contact = torch.where(defined, contact, rho_net[:, 0]).unsqueeze(1)
        gate = self.alpha * torch.sigmoid(self.gate(context)) * defined.unsqueeze(1)
        return rho_net + gate * (contact - rho_net), contact


def column_contact_reference(
    logits: Tensor,  # [B, w, h, h]
    floor: Tensor,  # [B, h, w] metres
    usable: Tensor,  # [B, h, w] bool
) -> Tensor:  # -> [B, h, w] contact distance (NaN where no row below meets the floor)
    """Per-cell loop version of :func:`column_attention` (for tests; small inputs)."""
    b, w, h, _ = logits.shape
    out = torch.full((b, h, w), float("nan"), dtype=logits.dtype)
    for n in range(b):
        for c in range(w):
            for i in range(h):
                js = [j for j in range(i, h) if usable[n, j, c]]
                if not js:
                    continue
                weights = torch.softmax(torch.stack([logits[n, c, i, j] for j in js]), dim=0)
                inv = sum(wt / floor[n, j, c].clamp(min=1e-3) for wt, j in zip(weights, js, strict=True))
                out[n, i, c] = 1.0 / inv
    return out
