"""Ray-Conditioned Multi-Image Fusion (paper sec:ccmif).

Alternating attention over F^(1/4) tokens, as in VGGT: local attention within one image, then
global attention across all images, with each token's camera ray in Plücker coordinates
``[r, o x r]`` (world frame) mapped by MLP_cam and added before global attention.

- Temporal mode: a causal mask (StreamVGGT) lets a step attend to itself and earlier steps, at most
  ``window - 1`` steps back. Streaming one step at a time keeps the keys / values of those past
  steps in a cache (Shazeer 2019), which gives the same output as the whole sequence at once and a
  flat per-step cost on long episodes (the cache never holds more than ``window - 1`` steps).
  Frames that share a step (the cameras of a rig) see each other.
- Multi-view mode: synchronised cameras attend to each other without a mask (no cache).

Tokens may be average-pooled by ``pool`` before attention to fit a CPU budget; the fused residual is
upsampled back onto F^(1/4) (with ``pool = 1`` the module attends over every F^(1/4) token).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from perception.priors.rays import camera_rays, plucker_rays, scale_intrinsics


class MultiHeadAttention(nn.Module):
    """Self-attention projections with ``scaled_dot_product_attention``; keys / values exposed for caching."""

    def __init__(self, channels: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(channels, 3 * channels)
        self.proj = nn.Linear(channels, channels)

    def split(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:  # [B, N, C] -> 3 x [B, heads, N, C / heads]
        b, n, c = x.shape
        q, k, v = self.qkv(x).view(b, n, 3, self.heads, c // self.heads).permute(2, 0, 3, 1, 4)
        return q, k, v

    def merge(self, o: Tensor) -> Tensor:  # [B, heads, N, dh] -> [B, N, C]
        b, h, n, dh = o.shape
        return self.proj(o.transpose(1, 2).reshape(b, n, h * dh))


class MLP(nn.Sequential):
    def __init__(self, c_in: int, hidden: int, c_out: int) -> None:
        super().__init__(nn.Linear(c_in, hidden), nn.GELU(), nn.Linear(hidden, c_out))


class LocalBlock(nn.Module):
    """Pre-norm transformer block attending within each image: ``[N_img, n, C]``."""

    def __init__(self, channels: int, heads: int) -> None:
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(channels), nn.LayerNorm(channels)
        self.attn = MultiHeadAttention(channels, heads)
        self.mlp = MLP(channels, 4 * channels, channels)

    def forward(self, x: Tensor, pos: Tensor) -> Tensor:  # x, pos: [N_img, n, C]
        q, k, v = self.attn.split(self.norm1(x + pos))
        x = x + self.attn.merge(F.scaled_dot_product_attention(q, k, v))
        return x + self.mlp(self.norm2(x))


class GlobalBlock(nn.Module):
    """Pre-norm transformer block attending across images; camera embedding added to its input."""

    def __init__(self, channels: int, heads: int) -> None:
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(channels), nn.LayerNorm(channels)
        self.attn = MultiHeadAttention(channels, heads)
        self.mlp = MLP(channels, 4 * channels, channels)

    def forward(
        self,
        x: Tensor,  # [B, M, C] tokens of the images being processed
        cam: Tensor,  # [B, M, C] E^cam of those tokens
        mask: Tensor | None = None,  # [M, M_keys] bool, True = may attend
        past: tuple[Tensor, Tensor] | None = None,  # cached (keys, values) [B, heads, m, dh] of earlier steps
    ) -> tuple[Tensor, Tensor, Tensor]:  # -> (x [B, M, C], keys, values of these tokens)
        q, k, v = self.attn.split(self.norm1(x + cam))
        keys, values = (k, v) if past is None else (torch.cat([past[0], k], 2), torch.cat([past[1], v], 2))
        x = x + self.attn.merge(F.scaled_dot_product_attention(q, keys, values, attn_mask=mask))
        return x + self.mlp(self.norm2(x)), k, v


@dataclass
class FusionCache:
    """Keys / values of the last ``window - 1`` steps per global block (temporal streaming).

    Attributes:
        keys: Per global block, a list of ``[B, heads, V * n, dh]`` tensors, oldest step first.
        values: Same layout as ``keys``.
        steps: Steps streamed since the last reset.
    """

    keys: list[list[Tensor]] = field(default_factory=list)
    values: list[list[Tensor]] = field(default_factory=list)
    steps: int = 0

    def past(self, block: int) -> tuple[Tensor, Tensor] | None:
        if not self.keys or not self.keys[block]:
            return None
        return torch.cat(self.keys[block], 2), torch.cat(self.values[block], 2)

    @property
    def batch_size(self) -> int | None:
        return self.keys[0][0].shape[0] if self.keys and self.keys[0] else None

    def num_cached_steps(self) -> int:
        return len(self.keys[0]) if self.keys else 0


def temporal_frame_mask(step_ids: Tensor, window: int) -> Tensor:  # [T] -> [T, T] bool
    """Frame ``i`` may attend frame ``j`` iff ``0 <= step_i - step_j < window`` (causal, bounded)."""
    diff = step_ids[:, None] - step_ids[None, :]
    return (diff >= 0) & (diff < window)


class RayConditionedFusion(nn.Module):
    """The fusion module: ``[B, T, C, h, w]`` F^(1/4) -> fused features of the same shape.

    Args:
        channels: C.
        blocks: Number of (local, global) block pairs.
        heads: Attention heads.
        pool: Token pooling factor over F^(1/4) (1, 2 or 4).
        window: Temporal mode: steps a step may see, itself included.
        mode: "temporal" or "multiview".
    """

    def __init__(self, channels: int, blocks: int, heads: int, pool: int, window: int, mode: str) -> None:
        super().__init__()
        if mode not in ("temporal", "multiview"):
            raise ValueError(f"RayConditionedFusion: mode must be 'temporal' or 'multiview', got {mode!r}")
        self.mode, self.pool, self.window = mode, int(pool), int(window)
        self.cam_mlp = MLP(6, channels, channels)  # MLP_cam on Plücker coordinates
        self.pos_mlp = MLP(3, channels, channels)  # camera-frame ray direction: position within the image
        self.local_blocks = nn.ModuleList([LocalBlock(channels, heads) for _ in range(blocks)])
        self.global_blocks = nn.ModuleList([GlobalBlock(channels, heads) for _ in range(blocks)])

    @torch.no_grad()
    def start_as_identity_(self) -> None:
        """Zero the last layer of every residual branch, so the module returns its input unchanged.

        For a warm start of a fused model from one without fusion (``GPOccModel.warm_start``): the
        fused model then begins exactly where the unfused one ends, and the branches still get
        gradients through their zeroed output layers (the zero-initialised residual of ControlNet
        and DiT's adaLN-Zero).
        """
        for block in (*self.local_blocks, *self.global_blocks):
            for layer in (block.attn.proj, block.mlp[-1]):
                layer.weight.zero_()
                layer.bias.zero_()

    # --- token preparation -------------------------------------------------------------------------
    def _tokens(
        self,
        feats: Tensor,  # [B, T, C, h, w]
        intrinsics: Tensor,  # [B, T, 3, 3] full resolution
        cam_to_world: Tensor,  # [B, T, 4, 4]
    ) -> tuple[Tensor, Tensor, Tensor, tuple[int, int]]:
        b, t, c, h, w = feats.shape
        if h % self.pool or w % self.pool:
            raise ValueError(
                f"RayConditionedFusion: F^(1/4) of {h} x {w} is not divisible by pool {self.pool}"
            )
        hp, wp = h // self.pool, w // self.pool
        x = feats.flatten(0, 1)
        if self.pool > 1:
            x = F.avg_pool2d(x, self.pool)
        tokens = x.flatten(2).transpose(1, 2).reshape(b, t, hp * wp, c)
        rays = camera_rays(scale_intrinsics(intrinsics, 1.0 / (4 * self.pool)), hp, wp)  # [B, T, hp, wp, 3]
        pos = self.pos_mlp(rays.reshape(b, t, hp * wp, 3))
        cam = self.cam_mlp(plucker_rays(rays, cam_to_world).reshape(b, t, hp * wp, 6))
        return tokens, pos, cam, (hp, wp)

    def _untokens(self, feats: Tensor, tokens_in: Tensor, tokens_out: Tensor, hw: tuple[int, int]) -> Tensor:
        b, t, c, h, w = feats.shape
        delta = (tokens_out - tokens_in).reshape(b * t, hw[0], hw[1], c).permute(0, 3, 1, 2)
        if self.pool > 1:
            delta = F.interpolate(delta, size=(h, w), mode="nearest")
        return feats + delta.reshape(b, t, c, h, w)

    def _local(self, x: Tensor, pos: Tensor, block: int) -> Tensor:  # [B, T, n, C]
        b, t, n, c = x.shape
        return self.local_blocks[block](x.reshape(b * t, n, c), pos.reshape(b * t, n, c)).reshape(b, t, n, c)

    # --- whole sequence -------------------------------------------------------------------------
    def forward(
        self,
        feats: Tensor,  # [B, T, C, h, w] F^(1/4)
        intrinsics: Tensor,  # [B, T, 3, 3] pixels, full resolution
        cam_to_world: Tensor,  # [B, T, 4, 4]
        step_ids: Tensor | None = None,  # [T] int, non-decreasing; default 0..T-1 (temporal mode only)
    ) -> Tensor:  # -> [B, T, C, h, w]
        b, t = feats.shape[:2]
        tokens, pos, cam, hw = self._tokens(feats, intrinsics, cam_to_world)
        n = tokens.shape[2]
        mask = None
        if self.mode == "temporal":
            if step_ids is None:
                step_ids = torch.arange(t, device=feats.device)
            frame_mask = temporal_frame_mask(step_ids.to(feats.device), self.window)
            mask = frame_mask.repeat_interleave(n, 0).repeat_interleave(n, 1)
        x = tokens
        for i, blk in enumerate(self.global_blocks):
            x = self._local(x, pos, i)
            x = blk(x.reshape(b, t * n, -1), cam.reshape(b, t * n, -1), mask)[0].reshape(b, t, n, -1)
        return self._untokens(feats, tokens, x, hw)

    # --- streaming ------------------------------------------------------------------------------
    def new_cache(self) -> FusionCache:
        return FusionCache([[] for _ in self.global_blocks], [[] for _ in self.global_blocks], 0)

    def stream(
        self,
        feats: Tensor,  # [B, V, C, h, w] F^(1/4) of the V synchronised frames of one step
        intrinsics: Tensor,  # [B, V, 3, 3]
        cam_to_world: Tensor,  # [B, V, 4, 4]
        cache: FusionCache,
        window: int | None = None,
    ) -> Tensor:  # -> [B, V, C, h, w]
        """One step: the new frames attend to each other and (temporal mode) to the cached steps.

        ``window`` (default: the module's) bounds the steps attended, this one included; the cache
        keeps the last ``window - 1``.
        """
        if self.mode == "multiview":
            return self.forward(feats, intrinsics, cam_to_world)
        b, v = feats.shape[:2]
        if cache.batch_size is not None and cache.batch_size != b:
            raise ValueError(
                f"RayConditionedFusion.stream: batch size {b} differs from the cached stream's {cache.batch_size}; "
                "call reset_stream() first"
            )
        tokens, pos, cam, hw = self._tokens(feats, intrinsics, cam_to_world)
        n = tokens.shape[2]
        x = tokens
        if window is not None and int(window) < 1:
            raise ValueError(f"RayConditionedFusion.stream: window must be >= 1, got {window}")
        keep = (self.window if window is None else int(window)) - 1
        for i, blk in enumerate(self.global_blocks):
            x = self._local(x, pos, i)
            x, k, val = blk(x.reshape(b, v * n, -1), cam.reshape(b, v * n, -1), None, cache.past(i))
            x = x.reshape(b, v, n, -1)
            cache.keys[i] = [*cache.keys[i], k][-keep:] if keep > 0 else []
            cache.values[i] = [*cache.values[i], val][-keep:] if keep > 0 else []
        cache.steps += 1
        return self._untokens(feats, tokens, x, hw)
