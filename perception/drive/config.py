"""Settings of GPOcc++ on the surround rig: the model (a :class:`GPOccConfig` preset) and its training.

The model is the indoor ``gpocc_pp`` preset (temporal Ray-Conditioned Multi-Image Fusion + Offset-Guided
Ray Anchoring, paper sec:gpoccpp) with the outdoor class set and street-scale geometry: ranges up to
``d_max`` = 60 m (the 200 x 200 grid's corner is 71 m away, the small grid's 35 m), Gaussians of
0.15-0.65 m standard deviation (voxels of 0.5 m instead of 0.08 m), longer ray extents and offsets.
In temporal mode the six views of a step share a step id, so they attend to each other without a mask
and to the cached past steps (the paper's multi-view setting streamed over time, sec:ccmif).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from gpocc_env.core.config import StrictConfig
from perception.losses import LossConfig
from perception.models.config import GPOccConfig, preset

# Street-scale geometry of the outdoor model (fields of GPOccConfig); see the module docstring.
DRIVE_MODEL_DEFAULTS: dict[str, Any] = {
    "class_set": "outdoor",
    "d_max": 60.0,
    "ray_extent_max": 4.0,
    "scale_min": 0.15,
    "scale_range": 0.5,
    "max_offset": 1.0,
    "num_anchors": 8,
    "feature_dim": 48,
    "backbone_widths": (16, 32, 64, 96),
    "head_hidden": 48,
    "fusion_heads": 4,
    "fusion_pool": 2,
    "cache_window": 4,
    "prune_tau": 0.0,
}


def drive_model_config(name: str = "gpocc_pp", **overrides: Any) -> GPOccConfig:
    """The outdoor model: preset ``name`` with :data:`DRIVE_MODEL_DEFAULTS`, then ``overrides``."""
    return preset(name, **{**DRIVE_MODEL_DEFAULTS, **overrides})


@dataclass(frozen=True)
class DriveTrainConfig(StrictConfig):
    """One training run on a drive data set (:mod:`perception.drive.train`).

    Attributes:
        data_dir: Train data set folder (:mod:`perception.data.drive`).
        out_dir: Run folder: ``train_state.pt`` (resumable) and ``model.pt``.
        preset: Model preset (``gpocc_pp``; ``gpocc`` trains the model without fusion).
        model: Overrides of :data:`DRIVE_MODEL_DEFAULTS` (GPOccConfig fields).
        image_size: ``(width, height)`` the model sees (the views are resized; H and W divisible by 16).
        clip_length: Steps per item: the first ``clip_length - 1`` stream without gradients into the
            fusion cache, the loss is the last step's (paper "Implementation Details").
        total_steps: Optimiser steps of the whole run.
        max_steps_this_run: Stop this process after that many steps (None: run to ``total_steps``).
        lr: Peak AdamW learning rate (the paper's nuScenes 4e-4).
        weight_decay: AdamW weight decay (0.01).
        warmup_steps: Linear warm-up steps, then cosine to ``min_lr_ratio * lr``.
        min_lr_ratio: Final lr fraction.
        grad_clip: Gradient norm clip (1.0).
        loss: The objective's weights (:class:`LossConfig`).
        checkpoint_every: Write ``train_state.pt`` and ``model.pt`` every that many steps.
        seed: Initial weights and item order.
        num_threads: torch threads (1 on a shared CPU).
        resume: Continue from ``out_dir/train_state.pt`` when it exists.
    """

    data_dir: str
    out_dir: str
    preset: str = "gpocc_pp"
    model: dict[str, Any] = field(default_factory=dict)
    image_size: tuple[int, int] = (128, 64)
    clip_length: int = 2
    total_steps: int = 3000
    max_steps_this_run: int | None = None
    lr: float = 4e-4
    weight_decay: float = 0.01
    warmup_steps: int = 100
    min_lr_ratio: float = 0.05
    grad_clip: float = 1.0
    loss: LossConfig = field(default_factory=LossConfig)
    checkpoint_every: int = 50
    seed: int = 0
    num_threads: int = 1
    resume: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "image_size", tuple(int(v) for v in self.image_size))
        w, h = self.image_size
        if w % 16 or h % 16 or w <= 0 or h <= 0:
            raise ValueError(
                f"DriveTrainConfig.image_size must be positive multiples of 16, got {self.image_size}"
            )
        for name in ("clip_length", "total_steps", "checkpoint_every", "num_threads"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"DriveTrainConfig.{name} must be >= 1, got {getattr(self, name)}")
        if isinstance(self.loss, dict):
            object.__setattr__(self, "loss", LossConfig.from_dict(self.loss))
        self.model_config()  # checks the model fields

    def model_config(self) -> GPOccConfig:
        return drive_model_config(self.preset, **self.model)

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["image_size"] = list(self.image_size)
        out["model"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.model.items()}
        if out["loss"].get("class_weights") is not None:
            out["loss"]["class_weights"] = list(out["loss"]["class_weights"])
        return out
