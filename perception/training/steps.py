"""What one optimiser step computes in each stage: the modules the training loop differentiates.

- :class:`TrainingStep` (stages "monocular" and "temporal"): the model and the paper's objective
  (:func:`perception.losses.total_loss`, paper eq. loss) plus the optional opacity (target, sparsity)
  and pixel-class terms; a temporal item's history frames run without gradients, their features cached.
- :class:`PriorStep` (stage "prior"): the geometry prior alone on the depth Huber loss (sec:loss).
- :class:`SemanticStep` (stage "semantic"): the Gaussians' class logits alone on the per-pixel class
  target (:mod:`perception.losses.pixel_semantics`), without anchors or splatting. Our addition:
  the splat costs about 10x the rest of a frame's step on the CPU (0.94 s against 0.08 s,
  benchmarks/results/perception.md, sixteenth session), so this stage gives the semantic head and the
  backbone an order of magnitude more frames in the same time.
- :func:`mirror_frames`: the left-right augmentation of the frame stages ("prior", "semantic").
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from gpocc_env.core.grid import VoxelGridSpec
from perception.data import local_grids_of
from perception.losses import (
    LossConfig,
    depth_huber_loss,
    opacity_sparsity,
    opacity_surface_loss,
    pixel_semantic_loss,
    total_loss,
)
from perception.models import GPOccModel
from perception.models.gpocc import GPOccOutput

# perception.losses.scal._bce_one computes -(log(x).clamp(max=100)), i.e. +inf at x = 0 (the clamp is
# meant for -log(x)); a floor of 1e-6 on the probabilities keeps every ratio > 0 and every loss finite.
PROB_FLOOR = 1e-6


class TrainingStep(nn.Module):
    """Model + objective as one module, so that DDP wraps the whole step (streaming included)."""

    def __init__(self, model: GPOccModel, loss: LossConfig) -> None:
        super().__init__()
        if loss.opacity_sparsity_weight > 0 and not model.config.splat.geometry_reads_opacity:
            raise ValueError(
                "LossConfig.opacity_sparsity_weight > 0 needs the opacity in the splat's geometry: without "
                "it nothing holds any opacity up and the penalty drives them all to 0; set the model's "
                'splat.opacity_geometry (or splat.opacity_gate) to true (--model-overrides \'{"splat": {"opacity_geometry": true}}\') '
                "or opacity_sparsity_weight to 0"
            )
        if (
            loss.opacity_sparsity_weight > 0
            and loss.opacity_sparsity == "log_occluded"
            and model.config.num_anchors < 2
        ):
            raise ValueError(
                "LossConfig.opacity_sparsity='log_occluded' pulls the Gaussians behind the first one of "
                f"each ray, and this model has num_anchors={model.config.num_anchors} (nothing behind): "
                "use the 'log' form, or a model with num_anchors >= 2"
            )
        self.model = model
        self.loss_config = loss

    def forward(self, batch: dict[str, Tensor], temporal: bool) -> tuple[Tensor, dict[str, Tensor]]:
        grids = local_grids_of(batch)
        model = self.model
        keys = ("images", "intrinsics", "cam_to_world", "depth")
        if not temporal:
            out = model(*(batch[k] for k in keys), local_grids=grids)
            frames = slice(None)
        else:
            t = batch["images"].shape[1]
            model.reset_stream()
            with torch.no_grad():  # history: features cached, no gradients (paper's stage 2)
                for i in range(t - 1):
                    model.stream_step(*(batch[k][:, i : i + 1] for k in keys))
            out = model.stream_step(
                *(batch[k][:, t - 1 :] for k in keys), local_grids=[row[-1:] for row in grids]
            )
            model.reset_stream()
            frames = slice(t - 1, None)
        # Floor the probabilities: a voxel no Gaussian reaches has exactly 0 for every class, so a class
        # present in the target but nowhere predicted gives sem_scal's BCE(0) (see PROB_FLOOR).
        loss, terms = total_loss(
            out.occupancy.clamp_min(PROB_FLOOR),
            batch["local_labels"][:, frames],
            batch["frustum"][:, frames],
            self.loss_config,
            pred_depth=out.predicted_depth,
            gt_depth=batch["depth"][:, frames],
            intrinsics=batch["intrinsics"][:, frames],
        )
        if self.loss_config.opacity_weight > 0:
            first = 0 if not temporal else batch["images"].shape[1] - 1
            opacity = self._opacity_term(out, batch, grids, first)
            loss = loss + self.loss_config.opacity_weight * opacity
            terms = {**terms, "opacity": opacity.detach(), "total": loss.detach()}
        if self.loss_config.opacity_sparsity_weight > 0:
            sparsity = opacity_sparsity(
                [g.opacities for row in out.gaussians_world for g in row],
                self.loss_config.opacity_sparsity,
                self.model.config.num_anchors,
            )
            loss = loss + self.loss_config.opacity_sparsity_weight * sparsity
            terms = {**terms, "opacity_sparsity": sparsity.detach(), "total": loss.detach()}
        if self.loss_config.pixel_semantic_weight > 0:
            if "labels" not in batch:
                raise ValueError(
                    "LossConfig.pixel_semantic_weight > 0 needs the rendered class images ('labels') in the "
                    "batch; this data set's items have none: set pixel_semantic_weight to 0"
                )
            pixel = self._pixel_semantic_term(out, batch["labels"][:, frames])
            loss = loss + self.loss_config.pixel_semantic_weight * pixel
            terms = {**terms, "pixel_semantics": pixel.detach(), "total": loss.detach()}
        return loss, terms

    @staticmethod
    def _pixel_semantic_term(out: GPOccOutput, labels: Tensor) -> Tensor:  # labels: [B, T', H, W]
        """The per-pixel class target over the output frames (unpruned in training: order (v, u, k))."""
        b, t, h, w = out.depth.shape
        sem = torch.stack([torch.stack([g.semantics for g in row]) for row in out.gaussians_world])
        sem = sem.reshape(b * t, h, w, -1, sem.shape[-1])  # [B*T', h, w, K, C-1]
        return pixel_semantic_loss(sem, labels.flatten(0, 1))

    @staticmethod
    def _opacity_term(
        out: GPOccOutput, batch: dict[str, Tensor], grids: list[list[VoxelGridSpec]], first: int
    ) -> Tensor:
        """The opacity target's BCE, averaged over the scored Gaussians of every output frame."""
        total, count = out.depth.sum() * 0.0, 0
        for b, row in enumerate(out.gaussians_world):
            for t, g in enumerate(row):
                s, n = opacity_surface_loss(
                    g.means,
                    g.opacities,
                    batch["local_labels"][b, first + t],
                    batch["frustum"][b, first + t],
                    grids[b][first + t],
                )
                total, count = total + s, count + n
        return total / max(count, 1)


class PriorStep(nn.Module):
    """Stage 0: the geometry prior alone, the depth loss on its range (paper sec:loss, L_depth; ``LossConfig.depth_loss``)."""

    def __init__(self, model: GPOccModel, loss: LossConfig) -> None:
        super().__init__()
        self.prior = model.prior
        self.loss_config = loss

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, Tensor]]:
        images, intrinsics = batch["images"], batch["intrinsics"]  # [B, T, 3, H, W]; [B, T, 3, 3] pixels
        b, t = images.shape[:2]
        pose = {"cam_to_world": batch["cam_to_world"].flatten(0, 1)} if self.prior.uses_pose else {}
        out = self.prior(images.flatten(0, 1), intrinsics.flatten(0, 1), **pose)
        c = self.loss_config

        def depth_loss(pred: Tensor) -> Tensor:  # [B*T, 1, h, w] range, metres -> []
            return depth_huber_loss(
                pred.view(b, t, *pred.shape[-2:]),
                batch["depth"],
                intrinsics,
                c.huber_delta,
                form=c.depth_loss,
            )  # batch["depth"]: [B, T, H, W] z-depth, metres

        depth = depth_loss(out.predicted_depth)
        stats = {"depth": depth.detach()}
        loss = depth
        if out.auxiliary_depth is not None:  # a second range of the prior's own (its floor contact)
            auxiliary = depth_loss(out.auxiliary_depth)
            loss = loss + auxiliary
            stats["auxiliary_depth"] = auxiliary.detach()
        return loss, {"total": loss.detach(), **stats}


class SemanticStep(nn.Module):
    """Stage "semantic": the per-pixel class target on the class logits (no anchors, no splat).

    Reads the frames' rendered class images (``labels``); the prior (at the occupancy stages' rate),
    the geometry features, the fusion and the Gaussian head's shared layers train, the heads' other
    outputs and the ray sampler's extent get no gradient. The depth Huber loss of the occupancy
    stages (``depth_weight``) stays in, so that a prior that predicts depth keeps it while its
    features learn the classes (with the sensor-depth prior it trains the backbone's own depth head,
    which fills the cells the sensor missed).
    """

    def __init__(self, model: GPOccModel, loss: LossConfig) -> None:
        super().__init__()
        self.model = model
        self.loss_config = loss

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, Tensor]]:
        if "labels" not in batch:
            raise ValueError(
                "OccupancyTrainConfig.semantic_steps > 0 needs the rendered class images ('labels') in the "
                "data set's items; this one has none: set semantic_steps to 0"
            )
        logits, pred = self.model.semantic_and_depth(
            batch["images"], batch["intrinsics"], batch["cam_to_world"], batch["depth"]
        )  # [B, T, h, w, K, C-1]; [B, T, h, w] range, metres
        pixel = pixel_semantic_loss(logits.flatten(0, 1), batch["labels"].flatten(0, 1))
        c = self.loss_config
        depth = depth_huber_loss(pred, batch["depth"], batch["intrinsics"], c.huber_delta, form=c.depth_loss)
        loss = pixel + c.depth_weight * depth
        return loss, {"total": loss.detach(), "pixel_semantics": pixel.detach(), "depth": depth.detach()}


def mirror_frames(batch: dict[str, Tensor], flip: Tensor) -> dict[str, Tensor]:
    """Mirror the frames where ``flip`` ([B] bool) is set: image and depth left-right, ``cx -> W - cx``.

    A mirrored frame is a valid frame of the mirrored scene, so the depth target stays exact. A
    ``cam_to_world`` gets its camera x axis negated, so that every pixel's ray keeps its world
    direction (the mirrored frame seen by a left-handed camera in the same world).
    """

    def mirrored(x: Tensor) -> Tensor:  # [B, ...] -> same, the flagged items flipped along the last axis
        return torch.where(flip.view(-1, *([1] * (x.ndim - 1))), x.flip(-1), x)

    out = dict(batch)
    width = batch["images"].shape[-1]
    out["images"] = mirrored(batch["images"])
    out["depth"] = mirrored(batch["depth"])
    if "labels" in batch:
        out["labels"] = mirrored(batch["labels"])
    k = batch["intrinsics"].clone()
    k[flip, :, 0, 2] = width - k[flip, :, 0, 2]
    out["intrinsics"] = k
    if "cam_to_world" in batch:
        c2w = batch["cam_to_world"].clone()  # [B, T, 4, 4]
        c2w[flip, :, :3, 0] = -c2w[flip, :, :3, 0]
        out["cam_to_world"] = c2w
    return out
