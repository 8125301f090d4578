"""The training objective (paper eq. loss): focal + Lovász + geo_scal + sem_scal on frustum voxels, + depth.

``L = L_focal(Y^fov) + L_lov(Y^fov) + L_scal^geo(Y^fov) + L_scal^sem(Y^fov) + L_depth`` where
``Y^fov`` are the voxels inside the camera frustum (the caller's ``mask``) whose label is not 255.
Each term has a configurable weight (all 1 in the paper).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch
from torch import Tensor

from gpocc_env.core.config import StrictConfig
from perception.losses.depth import DEPTH_LOSS_FORMS, DepthLossForm, depth_huber_loss
from perception.losses.focal import IGNORE_INDEX, focal_loss
from perception.losses.lovasz import lovasz_softmax
from perception.losses.opacity import SPARSITY_FORMS, SparsityForm
from perception.losses.scal import geo_scal_loss, sem_scal_loss

NUM_CLASSES: int = 12
CLASS_COUNTS: tuple[int, ...] = (NUM_CLASSES, 17)  # the indoor and outdoor sets of gpocc_env.core.classes


@dataclass(frozen=True)
class LossConfig(StrictConfig):
    """Weights and parameters of the objective.

    Attributes:
        focal_weight: Weight of the focal term.
        lovasz_weight: Weight of the Lovász-Softmax term.
        geo_scal_weight: Weight of MonoScene's geometry affinity term.
        sem_scal_weight: Weight of MonoScene's semantic affinity term.
        depth_weight: Weight of the Huber depth term.
        opacity_weight: Weight of the opacity target (``perception/losses/opacity.py``; our
            addition, 0 = the paper's objective), added by the training step, which has the
            Gaussians.
        opacity_sparsity_weight: Weight of the mean opacity of the Gaussians
            (:func:`perception.losses.opacity.opacity_sparsity`; our addition, 0 = the paper's
            objective): pushes the opacity of the Gaussians the occupancy does not need towards 0, so
            that the paper's pruning (tau = 0.01) removes them; needs the opacity in the splat's
            geometry (``SplatConfig.opacity_geometry``).
        opacity_sparsity: Its form, ``"l1"`` (the mean opacity), ``"log"`` (the reweighted L1 that
            sends the weak Gaussians below the pruning's tau and spares the opaque ones) or
            ``"log_occluded"`` (the log form on the Gaussians behind an opaque one on their ray only).
        pixel_semantic_weight: Weight of the per-pixel class target of the Gaussians' semantics
            (``perception/losses/pixel_semantics.py``; our addition, 0 = the paper's objective), added
            by the training step, which has the Gaussians and the rendered class images.
        focal_alpha: Focal alpha (0.25).
        focal_gamma: Focal gamma (2).
        class_weights: 12 per-class focal weights (e.g. from
            :func:`~perception.losses.focal.class_weights_from_frequencies`), or None for uniform.
        huber_delta: Huber threshold, metres.
        depth_loss: Form of the depth term: ``"huber"`` (the paper's) or ``"log_l1"`` (L1 of the log
            range; our addition, ``perception/losses/depth.py``).
    """

    focal_weight: float = 1.0
    lovasz_weight: float = 1.0
    geo_scal_weight: float = 1.0
    sem_scal_weight: float = 1.0
    depth_weight: float = 1.0
    opacity_weight: float = 0.0
    opacity_sparsity_weight: float = 0.0
    opacity_sparsity: SparsityForm = "l1"
    pixel_semantic_weight: float = 0.0
    focal_alpha: float = 0.25
    focal_gamma: float = 2.0
    class_weights: tuple[float, ...] | None = None
    huber_delta: float = 1.0
    depth_loss: DepthLossForm = "huber"

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name.endswith("_weight") and not float(getattr(self, f.name)) >= 0:
                raise ValueError(f"LossConfig.{f.name} must be >= 0, got {getattr(self, f.name)}")
        if self.opacity_sparsity not in SPARSITY_FORMS:
            raise ValueError(
                f"LossConfig.opacity_sparsity must be one of {SPARSITY_FORMS}, got {self.opacity_sparsity!r}"
            )
        if not 0 < self.focal_alpha <= 1:
            raise ValueError(f"LossConfig.focal_alpha must be in (0, 1], got {self.focal_alpha}")
        if self.focal_gamma < 0:
            raise ValueError(f"LossConfig.focal_gamma must be >= 0, got {self.focal_gamma}")
        if self.depth_loss not in DEPTH_LOSS_FORMS:
            raise ValueError(
                f"LossConfig.depth_loss must be one of {DEPTH_LOSS_FORMS}, got {self.depth_loss!r}"
            )
        if not self.huber_delta > 0:
            raise ValueError(f"LossConfig.huber_delta must be > 0, got {self.huber_delta}")
        if self.class_weights is not None:
            cw = tuple(float(w) for w in self.class_weights)
            if len(cw) not in CLASS_COUNTS or min(cw) < 0:
                raise ValueError(
                    f"LossConfig.class_weights must be {NUM_CLASSES} (indoor) or 17 (outdoor) "
                    f"non-negative values, got {cw}"
                )
            object.__setattr__(self, "class_weights", cw)


def total_loss(
    probs: Tensor,  # [..., X, Y, Z, 12] class probabilities (e.g. GPOccOutput.occupancy [B, T, ...])
    target: Tensor,  # [..., X, Y, Z] int class ids, 255 = unknown
    mask: Tensor | None,  # [..., X, Y, Z] bool: voxels inside the camera frustum (None = all)
    config: LossConfig = LossConfig(),
    pred_depth: Tensor | None = None,  # [B, T, h, w] predicted range along the ray, metres
    gt_depth: Tensor | None = None,  # [B, T, 4h, 4w] z-depth, metres, 0 = no hit
    intrinsics: Tensor | None = None,  # [B, T, 3, 3] pixels, full resolution (needed with depth)
) -> tuple[Tensor, dict[str, Tensor]]:
    """The weighted sum and its detached terms ``{"focal", "lovasz", "geo_scal", "sem_scal", "depth", "total"}``.

    The occupancy terms pool every frustum voxel of the batch (as MonoScene pools a batch).
    """
    num = probs.shape[-1]  # 12 (indoor) or 17 (outdoor)
    if num not in CLASS_COUNTS or probs.shape[:-1] != target.shape:
        raise ValueError(
            f"total_loss: probs {list(probs.shape)} must be target {list(target.shape)} + [{NUM_CLASSES}] "
            "(or + [17], the outdoor classes)"
        )
    if config.class_weights is not None and len(config.class_weights) != num:
        raise ValueError(
            f"total_loss: {len(config.class_weights)} class_weights for {num} classes; give one per class"
        )
    labels = target.long()
    if mask is not None:
        if mask.shape != target.shape:
            raise ValueError(f"total_loss: mask {list(mask.shape)} must match target {list(target.shape)}")
        labels = torch.where(mask.bool(), labels, torch.full_like(labels, IGNORE_INDEX))
    bad = (labels != IGNORE_INDEX) & ((labels < 0) | (labels >= num))
    if bool(bad.any()):
        raise ValueError(f"total_loss: target has ids outside 0..{num - 1} and {IGNORE_INDEX}")
    p = probs.reshape(-1, num)
    y = labels.reshape(-1)
    keep = y != IGNORE_INDEX
    p, y = p[keep], y[keep]
    cw = None if config.class_weights is None else torch.tensor(config.class_weights, dtype=p.dtype)
    terms = {
        "focal": focal_loss(p, y, config.focal_alpha, config.focal_gamma, cw),
        "lovasz": lovasz_softmax(p, y),
        "geo_scal": geo_scal_loss(p, y),
        "sem_scal": sem_scal_loss(p, y),
    }
    if gt_depth is not None:
        if pred_depth is None or intrinsics is None:
            raise ValueError("total_loss: gt_depth needs pred_depth and intrinsics too")
        terms["depth"] = depth_huber_loss(
            pred_depth, gt_depth, intrinsics, config.huber_delta, form=config.depth_loss
        )
    else:
        terms["depth"] = probs.sum() * 0.0
    weights = {
        "focal": config.focal_weight,
        "lovasz": config.lovasz_weight,
        "geo_scal": config.geo_scal_weight,
        "sem_scal": config.sem_scal_weight,
        "depth": config.depth_weight,
    }
    loss = sum(weights[k] * v for k, v in terms.items())
    out = {k: v.detach() for k, v in terms.items()}
    out["total"] = loss.detach()
    return loss, out
