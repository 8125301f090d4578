"""The GPOcc / GPOcc++ model: geometry prior -> (fusion) -> ray anchors (+ offsets) -> Gaussians -> occupancy.

Paper sec:gpocc (ray-based volumetric sampling, Gaussian prediction, opacity pruning) and sec:gpoccpp
(Ray-Conditioned Multi-Image Fusion, Offset-Guided Ray Anchoring), one module with the switches of
:class:`~perception.models.config.GPOccConfig`:

1. ``F, F^(1/4), d = GP(I)`` per image (the prior; d is the range along the unit ray).
2. Fusion (GPOcc++): ``F~^(1/4) = Fusion(F^(1/4), Plücker rays)``; without fusion ``F~ = F``.
3. Anchors ``x0 = (d + linspace(0, 1, K) * scale(F~)) r`` (camera frame), queries ``q = F~ (+) E``.
4. Offsets (GPOcc++): ``x = x0 + MLP_off(q)``; attributes ``MLP_gs(q)``.
5. Camera -> world with the pose; at inference, Gaussians with opacity < tau are pruned.
6. Optionally, each frame's Gaussians are splatted on its local grid (12-class probabilities).

Training (``model.train()``) keeps every Gaussian so that gradients reach all of them.

"With a single image the unfused features are used" (sec:oara) is the configuration without
fusion: ``preset("gpocc", offsets=True)`` refines the anchors from F^(1/4) itself. A temporal model
keeps fusing its first frame too (it attends to itself), so that streaming frame 1 and frame t go
through the same network as in training.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from gpocc_env.core.grid import VoxelGridSpec
from perception.gaussians import Gaussians, normalize, quat_multiply, rotmat_to_quat
from perception.models.config import GPOccConfig
from perception.models.fusion import FusionCache, RayConditionedFusion
from perception.models.geometry import DepthGeometryEncoder
from perception.models.heads import GaussianHead, OffsetHead
from perception.models.ray_sampling import RaySampler
from perception.priors import build_prior
from perception.priors.rays import camera_rays, scale_intrinsics
from perception.priors.sensor_depth import downsample_depth_to_range
from perception.splatting import gaussians_to_occupancy

_DEPTH_NET_PREFIX = "prior.depth_net."  # perception.priors.mono_depth.MonoDepthPrior.depth_net
_FLOOR_CONTACT_PREFIX = (
    "prior.floor_contact."  # MonoDepthPrior.floor_contact (perception/priors/floor_contact.py)
)
_FRESH_PRIOR_PREFIXES = (_DEPTH_NET_PREFIX, _FLOOR_CONTACT_PREFIX)  # prior parts that may start fresh


@dataclass
class GPOccOutput:
    """Per-frame outputs for a batch of ``B`` sequences of ``T`` frames.

    Attributes:
        gaussians_cam: ``[B][T]`` Gaussians in each frame's camera frame (pruned at inference).
        gaussians_world: ``[B][T]`` the same Gaussians in the world frame.
        depth: ``[B, T, H/4, W/4]`` range along the unit ray used for the anchors, metres.
        predicted_depth: ``[B, T, H/4, W/4]`` the prior's predicted range before any sensor depth
            replaced it (what the depth loss supervises).
        anchors_cam: ``[B, T, N, 3]`` ray anchors before offsets (N = H/4 * W/4 * K, order (v, u, k)).
        offsets_cam: ``[B, T, N, 3]`` residuals of Offset-Guided Ray Anchoring, or None when off.
        occupancy: ``[B, T, X, Y, Z, 12]`` class probabilities of each frame's Gaussians on its local
            grid, or None when no grids were given.
    """

    gaussians_cam: list[list[Gaussians]]
    gaussians_world: list[list[Gaussians]]
    depth: Tensor
    predicted_depth: Tensor
    anchors_cam: Tensor
    offsets_cam: Tensor | None
    occupancy: Tensor | None


class GPOccModel(nn.Module):
    """GPOcc / GPOcc++ (see the module docstring).

    Args:
        config: All switches and sizes.
    """

    def __init__(self, config: GPOccConfig) -> None:
        super().__init__()
        self.config = config
        c = config.feature_dim
        self.prior = build_prior(config)
        if self.prior.out_channels != c:
            raise ValueError(f"GPOccModel: prior gives {self.prior.out_channels} channels, config wants {c}")
        self.fusion = (
            RayConditionedFusion(
                c,
                config.fusion_blocks,
                config.fusion_heads,
                config.fusion_pool,
                config.cache_window,
                config.fusion,
            )
            if config.uses_fusion
            else None
        )
        self.sampler = RaySampler(c, config.num_anchors, config.head_hidden, config.ray_extent_max)
        self.gaussian_head = GaussianHead(
            c, config.head_hidden, config.scale_min, config.scale_range, config.num_classes - 1
        )
        self.offset_head = OffsetHead(c, config.head_hidden, config.max_offset) if config.offsets else None
        self.geometry = DepthGeometryEncoder(c, config.geometry_hidden) if config.geometry_features else None
        self.backbone_geometry = (
            DepthGeometryEncoder(config.backbone_widths[1], config.geometry_hidden)
            if config.geometry_backbone
            else None
        )
        self._cache: FusionCache | None = None

    # --- public API -----------------------------------------------------------------------------
    def forward(
        self,
        images: Tensor,  # [B, T, 3, H, W] RGB in [0, 1]
        intrinsics: Tensor,  # [B, T, 3, 3] pixels, full resolution
        cam_to_world: Tensor,  # [B, T, 4, 4] OpenCV camera to world
        depth: Tensor | None = None,  # [B, T, H, W] z-depth metres (the sensor-depth prior needs it)
        local_grids: Sequence[Sequence[VoxelGridSpec]] | None = None,  # [B][T] grid of each frame
        step_ids: Tensor | None = None,  # [T] int step of each frame (temporal fusion; default 0..T-1)
    ) -> GPOccOutput:
        """Whole sequences at once (training, evaluation).

        Temporal fusion uses the causal, window-bounded mask; multi-view fusion lets the T frames
        attend to each other; without fusion the frames are independent.
        """
        prior, fused = self._fused_features(images, intrinsics, cam_to_world, depth, local_grids, step_ids)
        return self._decode(prior, fused, cam_to_world, local_grids)

    def semantic_and_depth(
        self,
        images: Tensor,  # [B, T, 3, H, W] RGB in [0, 1]
        intrinsics: Tensor,  # [B, T, 3, 3] pixels, full resolution
        cam_to_world: Tensor,  # [B, T, 4, 4] OpenCV camera to world
        depth: Tensor | None = None,  # [B, T, H, W] z-depth metres (the sensor-depth prior needs it)
    ) -> tuple[Tensor, Tensor]:  # -> [B, T, H/4, W/4, K, C-1] logits, [B, T, H/4, W/4] range (m)
        """The Gaussians' class logits and the prior's predicted range, without anchors or splat.

        What the pixel class stage trains (``perception.training.steps.SemanticStep``); the same
        values as the ``semantics`` of :meth:`forward`'s unpruned Gaussians (order (v, u, k)) and
        its ``predicted_depth``.
        """
        prior, fused = self._fused_features(images, intrinsics, cam_to_world, depth)
        logits = self.gaussian_head(fused.permute(0, 1, 3, 4, 2), self.sampler.embedding).semantics
        return logits, prior[2]

    def reset_stream(self) -> None:
        """Forget the cached past steps (start of an episode)."""
        self._cache = None

    def stream_step(
        self,
        images: Tensor,  # [B, V, 3, H, W] the V synchronised frames of one step
        intrinsics: Tensor,  # [B, V, 3, 3]
        cam_to_world: Tensor,  # [B, V, 4, 4]
        depth: Tensor | None = None,  # [B, V, H, W]
        local_grids: Sequence[Sequence[VoxelGridSpec]] | None = None,  # [B][V]
        window: int | None = None,
    ) -> GPOccOutput:
        """One step of a stream: temporal fusion attends to the cached steps, then caches this one.

        Streaming steps one at a time gives the output of :meth:`forward` on the whole sequence
        (with ``step_ids`` = the step of each frame), up to float rounding.

        Args:
            window: Steps this one may attend, itself included (the cache keeps ``window - 1``);
                None: the config's ``cache_window``. A stream should keep one window throughout.
        """
        self._check_inputs(images, intrinsics, cam_to_world, depth, local_grids)
        prior = self._run_prior(images, intrinsics, cam_to_world, depth)
        fused = prior[0]
        if self.fusion is not None:
            if self._cache is None:
                self._cache = self.fusion.new_cache()
            fused = self.fusion.stream(prior[0], intrinsics, cam_to_world, self._cache, window)
        return self._decode(prior, fused, cam_to_world, local_grids)

    @property
    def cached_steps(self) -> int:
        """Steps currently held in the key/value cache (at most ``cache_window - 1``)."""
        return 0 if self._cache is None else self._cache.num_cached_steps()

    def with_prune_tau(self, prune_tau: float) -> GPOccModel:
        """The same weights with another opacity-pruning threshold (a new model in eval mode on the
        same device; ``self`` when the threshold is its own)."""
        if prune_tau == self.config.prune_tau:
            return self
        device = next(self.parameters()).device
        out = GPOccModel(self.config.replace(prune_tau=prune_tau))
        out.load_state_dict(self.state_dict())
        return out.to(device).eval()

    def num_parameters(self) -> dict[str, int]:
        """Parameter counts per component and in total."""
        parts: dict[str, nn.Module | None] = {
            "prior": self.prior,
            "fusion": self.fusion,
            "ray_sampler": self.sampler,
            "gaussian_head": self.gaussian_head,
            "offset_head": self.offset_head,
            "geometry": self.geometry,
            "backbone_geometry": self.backbone_geometry,
        }
        counts = {k: sum(p.numel() for p in m.parameters()) if m is not None else 0 for k, m in parts.items()}
        counts["total"] = sum(p.numel() for p in self.parameters())
        return counts

    def warm_start(self, state: dict[str, Tensor]) -> list[str]:
        """Load the weights of a model with the same or fewer optional modules (fusion, offsets, geometry).

        ``preset("gpocc_pp")`` from a trained ``preset("gpocc")``, for instance: every weight of the
        source is copied and the modules it lacks start as identities (a fusion that returns its
        input, offsets of 0), so the new model begins exactly where the source ends and its
        training adds the new modules to a working model instead of to random features (the
        paper's staged training, sec:impl, warm-starts the same way from a monocular model).

        Args:
            state: A ``state_dict`` of a ``GPOccModel``.

        Returns:
            The names of the modules that started fresh (empty for the same architecture): the
            optional modules, which start as identities, ``"prior.depth_net"`` when a
            ``"mono_depth"`` prior's depth network is absent, which keeps its initial weights, and
            ``"prior.floor_contact"`` when its floor contact is (it starts closed, the identity).

        Raises:
            ValueError: the source has weights this model lacks, a module only in part, or weights
                of another shape (another backbone, feature width or K).
        """
        optional = {
            "fusion": self.fusion,
            "offset_head": self.offset_head,
            "geometry": self.geometry,
            "backbone_geometry": self.backbone_geometry,
        }
        try:
            result = self.load_state_dict(state, strict=False)
        except RuntimeError as exc:
            raise ValueError(f"GPOccModel.warm_start: weights of another shape: {exc}") from exc
        if result.unexpected_keys:
            raise ValueError(
                "GPOccModel.warm_start: the source has weights this model lacks "
                f"({result.unexpected_keys[:3]}...): start from a model without those modules"
            )
        # A "mono_depth" prior's depth network may be absent (an RGB-D or built-in model's backbone
        # under a new depth network): it keeps its initial weights, which stage 0 then trains. So
        # may its floor contact (it starts as the identity on the network's distance, alpha = 0).
        fresh_prior = []
        for prefix in _FRESH_PRIOR_PREFIXES:
            module = {key for key in self.state_dict() if key.startswith(prefix)}
            lacking = module & set(result.missing_keys)
            if lacking not in (set(), module):
                raise ValueError(f"GPOccModel.warm_start: the source has only part of {prefix}*")
            if lacking:
                fresh_prior.append(prefix.rstrip("."))
        missing = [key for key in result.missing_keys if not key.startswith(_FRESH_PRIOR_PREFIXES)]
        # each of this model's keys -> its top-level module ("fusion.cam_mlp.0.weight" -> "fusion")
        module_of = {key: key.split(".", 1)[0] for key in self.state_dict()}
        fresh = sorted({module_of[key] for key in missing})
        whole = {key for key, module in module_of.items() if module in fresh}
        if not set(fresh) <= optional.keys() or set(missing) != whole:
            absent = [key for key in missing if module_of[key] not in optional]
            raise ValueError(
                "GPOccModel.warm_start: the source lacks weights that are not a whole optional module "
                f"({(absent or missing)[:3]}...); only {sorted(optional)}, {_DEPTH_NET_PREFIX}* and "
                f"{_FLOOR_CONTACT_PREFIX}* may be absent"
            )
        for name in fresh:
            optional[name].start_as_identity_()
        return fresh + fresh_prior

    # --- internals ------------------------------------------------------------------------------
    def _fused_features(
        self,
        images: Tensor,  # [B, T, 3, H, W]
        intrinsics: Tensor,  # [B, T, 3, 3]
        cam_to_world: Tensor,  # [B, T, 4, 4]
        depth: Tensor | None,  # [B, T, H, W]
        local_grids: Sequence[Sequence[VoxelGridSpec]] | None = None,
        step_ids: Tensor | None = None,  # [T]
    ) -> tuple[
        tuple[Tensor, Tensor, Tensor, Tensor], Tensor
    ]:  # -> (what _run_prior returns, F~ [B, T, C, h, w])
        """Checked inputs -> the prior's outputs and the whole-sequence fused features (no streaming)."""
        self._check_inputs(images, intrinsics, cam_to_world, depth, local_grids)
        prior = self._run_prior(images, intrinsics, cam_to_world, depth)
        if self.fusion is None:
            return prior, prior[0]
        return prior, self.fusion(prior[0], intrinsics, cam_to_world, step_ids)

    def _check_inputs(self, images, intrinsics, cam_to_world, depth, local_grids) -> None:
        if images.ndim != 5 or images.shape[2] != 3:
            raise ValueError(f"GPOccModel: images must be [B, T, 3, H, W], got {list(images.shape)}")
        b, t = images.shape[:2]
        if tuple(intrinsics.shape) != (b, t, 3, 3):
            raise ValueError(f"GPOccModel: intrinsics must be [{b}, {t}, 3, 3], got {list(intrinsics.shape)}")
        if tuple(cam_to_world.shape) != (b, t, 4, 4):
            raise ValueError(
                f"GPOccModel: cam_to_world must be [{b}, {t}, 4, 4], got {list(cam_to_world.shape)}"
            )
        if depth is not None and tuple(depth.shape) != (b, t, *images.shape[-2:]):
            raise ValueError(
                f"GPOccModel: depth must be [{b}, {t}, {images.shape[-2]}, {images.shape[-1]}], got {list(depth.shape)}"
            )
        if self.config.prior == "sensor_depth" and depth is None:
            raise ValueError("GPOccModel: the sensor_depth prior needs depth [B, T, H, W] (z-depth, metres)")
        if local_grids is not None and (len(local_grids) != b or any(len(row) != t for row in local_grids)):
            raise ValueError(
                f"GPOccModel: local_grids must be a [B={b}][T={t}] nested sequence of VoxelGridSpec"
            )

    def _run_prior(
        self, images: Tensor, intrinsics: Tensor, cam_to_world: Tensor, depth: Tensor | None
    ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Run the prior on all B * T images at once (and add the geometry features when on).

        Returns:
            F^(1/4) ``[B, T, C, h, w]``, the range ``d`` and the predicted range ``[B, T, h, w]``, and
            the unit rays of the 1/4-resolution pixels ``[B, T, h, w, 3]`` (camera frame), which the
            geometry features and the anchors share.
        """
        b, t = images.shape[:2]
        flat_depth = None if depth is None else depth.flatten(0, 1)
        k = intrinsics.to(images.dtype)
        h4, w4 = images.shape[-2] // 4, images.shape[-1] // 4
        rays = camera_rays(scale_intrinsics(k, 0.25), h4, w4)  # [B, T, h, w, 3] camera
        pose = {"cam_to_world": cam_to_world.flatten(0, 1)} if self.prior.uses_pose else {}
        if self.backbone_geometry is None:
            out = self.prior(images.flatten(0, 1), k.flatten(0, 1), flat_depth, **pose)
        else:  # the measured range (0 where none), as the sensor prior reduces it
            rng, valid = downsample_depth_to_range(
                flat_depth.to(images.dtype), k.flatten(0, 1), 4, self.config.sensor_depth_reduce
            )
            extra = self.backbone_geometry(rng[:, 0], rays.flatten(0, 1), cam_to_world.flatten(0, 1))
            out = self.prior(images.flatten(0, 1), k.flatten(0, 1), flat_depth, quarter_extra=extra * valid)
        feats = out.features_quarter  # [B*T, C, h, w]
        if self.geometry is not None:
            feats = feats + self.geometry(out.depth[:, 0], rays.flatten(0, 1), cam_to_world.flatten(0, 1))
        f4 = feats.unflatten(0, (b, t))  # [B, T, C, h, w]
        depth_bt = out.depth.unflatten(0, (b, t))[:, :, 0]
        return f4, depth_bt, out.predicted_depth.unflatten(0, (b, t))[:, :, 0], rays

    def _decode(
        self,
        prior: tuple[
            Tensor, Tensor, Tensor, Tensor
        ],  # what _run_prior returns (F^(1/4), d, predicted d, rays)
        fused: Tensor,  # [B, T, C, h, w]
        cam_to_world: Tensor,  # [B, T, 4, 4]
        local_grids: Sequence[Sequence[VoxelGridSpec]] | None,
    ) -> GPOccOutput:
        """Anchors, offsets and Gaussian attributes from the (fused) features; prune; splat."""
        f4, depth, predicted, rays = prior  # rays: [B, T, h, w, 3] camera
        b, t, _, h, w = f4.shape
        dtype = f4.dtype
        k = self.config.num_anchors
        feats = fused.permute(0, 1, 3, 4, 2)  # [B, T, h, w, C]
        anchors, _ = self.sampler.anchors(depth, rays, feats)  # [B, T, h, w, K, 3]
        # Anchor queries q = F~ (+) E (sec:ray, sec:oara), broadcast inside the heads.
        emb = self.sampler.embedding
        attrs = self.gaussian_head(feats, emb)
        anchors = anchors.reshape(b, t, h * w * k, 3)
        offsets = None
        means = anchors
        if self.offset_head is not None:
            offsets = self.offset_head(feats, emb).reshape(b, t, h * w * k, 3)
            means = anchors + offsets
        scales = attrs.scales.reshape(b, t, -1, 3)
        rots = attrs.rotations.reshape(b, t, -1, 4)
        opac = attrs.opacities.reshape(b, t, -1)
        sem = attrs.semantics.reshape(b, t, -1, attrs.semantics.shape[-1])
        # Camera -> world: mu_w = R mu_c + o, q_w = q_R * q_c (Gaussians.transform, batched).
        c2w = cam_to_world.to(dtype)
        R, o = c2w[..., :3, :3], c2w[..., :3, 3]
        means_w = means @ R.transpose(-1, -2) + o.unsqueeze(-2)
        rots_w = normalize(quat_multiply(rotmat_to_quat(R).unsqueeze(-2).expand_as(rots), rots))
        fields = [means, means_w, scales, rots, rots_w, opac.unsqueeze(-1), sem]
        sizes = [f.shape[-1] for f in fields]
        packed = torch.cat(fields, dim=-1)  # [B, T, N, 29]: one gather per frame when pruning
        g_cam: list[list[Gaussians]] = []
        g_world: list[list[Gaussians]] = []
        for bi in range(b):
            row_c, row_w = [], []
            for ti in range(t):
                frame = packed[bi, ti]
                if not self.training:  # opacity pruning a < tau at inference only (sec:gs2occ)
                    frame = frame[opac[bi, ti] >= self.config.prune_tau]
                mc, mw, sc, rc, rw, op, se = frame.split(sizes, dim=-1)
                row_c.append(Gaussians(mc, sc, rc, op.squeeze(-1), se))
                row_w.append(Gaussians(mw, sc, rw, op.squeeze(-1), se))
            g_cam.append(row_c)
            g_world.append(row_w)
        occupancy = None
        if local_grids is not None:
            occupancy = self._splat(g_world, local_grids)
        return GPOccOutput(g_cam, g_world, depth, predicted, anchors, offsets, occupancy)

    def _splat(
        self, g_world: list[list[Gaussians]], local_grids: Sequence[Sequence[VoxelGridSpec]]
    ) -> Tensor:
        shapes = {grid.shape for row in local_grids for grid in row}
        if len(shapes) != 1:
            raise ValueError(
                f"GPOccModel: all local grids must share one shape to be stacked, got {sorted(shapes)}"
            )
        occ = [
            torch.stack(
                [
                    gaussians_to_occupancy(g, grid, self.config.splat)
                    for g, grid in zip(gs, grids, strict=True)
                ]
            )
            for gs, grids in zip(g_world, local_grids, strict=True)
        ]
        return torch.stack(occ)
