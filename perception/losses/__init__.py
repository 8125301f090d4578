"""Training losses (paper sec:loss): focal, Lovász-Softmax, geo_scal, sem_scal, Huber depth (+ our opacity and per-pixel class targets)."""

from __future__ import annotations

from perception.losses.depth import depth_huber_loss
from perception.losses.focal import IGNORE_INDEX, class_weights_from_frequencies, focal_loss
from perception.losses.lovasz import lovasz_softmax
from perception.losses.opacity import opacity_sparsity, opacity_surface_loss
from perception.losses.pixel_semantics import pixel_semantic_loss
from perception.losses.scal import geo_scal_loss, sem_scal_loss
from perception.losses.total import LossConfig, total_loss

__all__ = [
    "IGNORE_INDEX",
    "LossConfig",
    "class_weights_from_frequencies",
    "depth_huber_loss",
    "focal_loss",
    "geo_scal_loss",
    "lovasz_softmax",
    "opacity_sparsity",
    "opacity_surface_loss",
    "pixel_semantic_loss",
    "sem_scal_loss",
    "total_loss",
]
