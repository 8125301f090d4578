"""Typed configuration of a training run (paper "Implementation Details").

The paper: AdamW (weight decay 0.01), lr linearly warmed up for 1000 iterations to 2e-4 then cosine,
gradient clipping 1.0; for temporal models a two-stage schedule: a monocular stage (current frame
only) then a temporal stage (frames in order, earlier frames' features cached and fed to the
current one). Our defaults keep the recipe and shrink the lengths to what a CPU run allows.

The paper's geometry priors come pretrained (Depth-Anything-V2, VGGT; sec:ray); our built-in prior is
trained from scratch, so an optional stage 0 ("prior") first trains the prior alone on the depth
loss, at a larger batch (it costs a few milliseconds per frame against the full model's Gaussian
splatting), before the occupancy stages.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal

from gpocc_env.core.config import StrictConfig
from perception.losses import LossConfig
from perception.models import PRESETS, GPOccConfig, preset
from perception.models.config import PresetName

DeviceName = Literal["auto", "cpu", "cuda"]
_DEVICES: tuple[str, ...] = ("auto", "cpu", "cuda")
# Fields added after training states were first written: a state without one counts as its default.
_FIELDS_ADDED_SINCE_FIRST_STATE: tuple[str, ...] = (
    "freeze_prior",
    "prior_lr_scale",
    "fresh_lr_scale",
    "semantic_steps",
    "semantic_batch_size",
    "semantic_lr",
    "prior_data_dirs",
)


@dataclass(frozen=True)
class OccupancyTrainConfig(StrictConfig):
    """One training run.

    Attributes:
        data_dir: Training data set folder (``perception.data`` manifest).
        out_dir: Run folder: ``train_state.pt`` (resumable), ``model.pt`` (the model checkpoint), ``tb/``.
        preset: Model preset (:data:`perception.models.PRESETS`).
        model_overrides: Fields of :class:`GPOccConfig` changed from the preset (None = none).
        init_checkpoint: Start from this model checkpoint's weights (e.g. a finished stage 1); a model
            without fusion or offsets may start a preset with them, which begin as identities
            (``GPOccModel.warm_start``).
        prior_steps: Stage 0 optimiser steps: the geometry prior alone on the depth loss (frames,
            ``prior_batch_size`` per process, randomly mirrored left-right); 0 = no stage 0.
        prior_data_dirs: More data set folders whose frames stage 0 draws from beside ``data_dir``'s
            (the depth loss needs no occupancy, so a depth network can learn from more rooms than
            the occupancy stages train on); () = ``data_dir`` only.
        prior_batch_size: Frames per process and stage-0 step.
        prior_lr: Peak learning rate of stage 0 (None = ``lr``).
        freeze_prior: Keep the geometry prior's weights fixed in the occupancy stages (the stage-0
            prior as a fixed feature extractor, the way a pretrained prior can be used); the depth
            loss is still computed and logged but moves nothing. Needs ``prior_steps = 0``: train
            stage 0 in its own run and start this one from it (``init_checkpoint``).
        prior_lr_scale: The geometry prior's learning rate in the occupancy stages, as a fraction of
            the heads' (1 = one rate for the whole model). Below 1 the prior's features still adapt
            to the occupancy objective while moving away from stage 0's depth more slowly; stage 0
            itself uses ``prior_lr``. Not with ``freeze_prior``.
        fresh_lr_scale: The learning rate of the modules that start as identities because
            ``init_checkpoint`` lacks them (``GPOccModel.warm_start``: fusion, offsets, geometry), as a
            multiple of the heads' in the occupancy stages. Their output layers start at zero and
            AdamW moves a weight by about the lr per step, so at a fine-tune's lr (3e-5 to 1e-4) a
            new module stays near zero for thousands of steps (1 = one rate).
        semantic_steps: Steps of the stage "semantic", after stage 0 and before stage 1: the Gaussians'
            class logits alone on the per-pixel class target (``perception.losses.pixel_semantics``,
            no splatting, about a tenth of a stage-1 step per frame on a CPU), frames randomly
            mirrored; needs data sets with class images. 0 = none (our addition, not the paper's).
        semantic_batch_size: Frames per process and semantic step.
        semantic_lr: Peak learning rate of the semantic stage (None = ``lr``); the prior's group
            follows it at ``prior_lr_scale``, as in the occupancy stages.
        monocular_steps: Stage 1 optimiser steps (T = 1 frames).
        temporal_steps: Stage 2 steps (clips of ``clip_length`` frames; history features cached).
            Needs a preset with temporal fusion.
        clip_length: Frames per stage-2 clip: ``clip_length - 1`` cached history frames + the current one.
        batch_size: Items per process and step.
        lr: Peak learning rate (each stage warms up to it, then cosine-decays to ``min_lr_ratio * lr``).
        min_lr_ratio: Final learning rate as a fraction of ``lr``.
        warmup_steps: Linear warm-up steps at the start of each stage.
        weight_decay: AdamW weight decay (0.01).
        grad_clip: Max gradient norm (1.0).
        loss: Loss weights.
        seed: Seed of the initial weights and the data order.
        checkpoint_every: Steps between ``train_state.pt`` / ``model.pt`` writes (and at the end).
        log_every: Steps between TensorBoard scalars.
        resume: Continue from ``out_dir/train_state.pt`` when it exists (exact: same weights as uninterrupted).
        device: "auto" (cuda when available), "cpu" or "cuda".
        num_threads: torch intra-op threads per process (0 = torch's default).
        progress: tqdm bar (rank 0).
        max_steps_this_run: Stop after this many steps in this call (None = run to the end); the state
            is saved so that a resumed run continues (used to test resumption, and to split long runs).
    """

    data_dir: str
    out_dir: str
    preset: PresetName = "gpocc_pp"
    model_overrides: dict[str, Any] | None = None
    init_checkpoint: str | None = None
    prior_steps: int = 0
    prior_data_dirs: tuple[str, ...] = ()
    prior_batch_size: int = 8
    prior_lr: float | None = None
    freeze_prior: bool = False
    prior_lr_scale: float = 1.0
    fresh_lr_scale: float = 1.0
    semantic_steps: int = 0
    semantic_batch_size: int = 4
    semantic_lr: float | None = None
    monocular_steps: int = 1000
    temporal_steps: int = 0
    clip_length: int = 4
    batch_size: int = 1
    lr: float = 2e-4
    min_lr_ratio: float = 0.05
    warmup_steps: int = 100
    weight_decay: float = 0.01
    grad_clip: float = 1.0
    loss: LossConfig = field(default_factory=LossConfig)
    seed: int = 0
    checkpoint_every: int = 100
    log_every: int = 10
    resume: bool = True
    device: DeviceName = "auto"
    num_threads: int = 0
    progress: bool = True
    max_steps_this_run: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "data_dir", str(self.data_dir))
        object.__setattr__(self, "out_dir", str(self.out_dir))
        object.__setattr__(self, "prior_data_dirs", tuple(str(d) for d in self.prior_data_dirs))
        if self.prior_data_dirs and not self.prior_steps:
            raise ValueError(
                "OccupancyTrainConfig.prior_data_dirs needs prior_steps > 0 (only stage 0 reads them)"
            )
        if self.preset not in PRESETS:
            raise ValueError(f"OccupancyTrainConfig.preset must be one of {PRESETS}, got {self.preset!r}")
        for name in (
            "prior_steps",
            "semantic_steps",
            "monocular_steps",
            "temporal_steps",
            "warmup_steps",
            "num_threads",
            "seed",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"OccupancyTrainConfig.{name} must be a non-negative int, got {v!r}")
        for name in (
            "clip_length",
            "batch_size",
            "prior_batch_size",
            "semantic_batch_size",
            "checkpoint_every",
            "log_every",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"OccupancyTrainConfig.{name} must be a positive int, got {v!r}")
        if self.total_steps == 0:
            raise ValueError(
                "OccupancyTrainConfig: prior_steps + semantic_steps + monocular_steps + temporal_steps must be > 0"
            )
        if not self.lr > 0 or not 0 <= self.min_lr_ratio <= 1:
            raise ValueError(
                f"OccupancyTrainConfig: need lr > 0 and 0 <= min_lr_ratio <= 1, got {self.lr}, {self.min_lr_ratio}"
            )
        for name in ("prior_lr", "semantic_lr"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise ValueError(f"OccupancyTrainConfig.{name} must be > 0 or None, got {v}")
        if not isinstance(self.freeze_prior, bool):
            raise ValueError(f"OccupancyTrainConfig.freeze_prior must be a bool, got {self.freeze_prior!r}")
        if self.freeze_prior and self.prior_steps:
            raise ValueError(
                "OccupancyTrainConfig: freeze_prior=True with prior_steps > 0 would freeze the prior stage 0 trains; "
                "run stage 0 alone, then start the occupancy run from its model.pt (init_checkpoint)"
            )
        if not 0 < self.prior_lr_scale <= 1:
            raise ValueError(
                f"OccupancyTrainConfig.prior_lr_scale must be in (0, 1], got {self.prior_lr_scale!r}"
            )
        if not self.fresh_lr_scale > 0:
            raise ValueError(f"OccupancyTrainConfig.fresh_lr_scale must be > 0, got {self.fresh_lr_scale!r}")
        if self.freeze_prior and self.prior_lr_scale != 1:
            raise ValueError(
                "OccupancyTrainConfig: freeze_prior=True keeps the prior fixed, so prior_lr_scale "
                f"{self.prior_lr_scale} would do nothing; set one of them"
            )
        if self.weight_decay < 0 or not self.grad_clip > 0:
            raise ValueError(
                f"OccupancyTrainConfig: need weight_decay >= 0 and grad_clip > 0, got {self.weight_decay}, {self.grad_clip}"
            )
        if self.device not in _DEVICES:
            raise ValueError(f"OccupancyTrainConfig.device must be one of {_DEVICES}, got {self.device!r}")
        if self.max_steps_this_run is not None and self.max_steps_this_run < 1:
            raise ValueError(
                f"OccupancyTrainConfig.max_steps_this_run must be >= 1 or None, got {self.max_steps_this_run}"
            )
        if not isinstance(self.loss, LossConfig):
            raise ValueError(
                f"OccupancyTrainConfig.loss must be a LossConfig, got {type(self.loss).__name__}"
            )
        model = self.model_config()  # validates the overrides
        if self.temporal_steps > 0:
            if model.fusion != "temporal":
                raise ValueError(
                    f"OccupancyTrainConfig: temporal_steps > 0 needs a model with temporal fusion; preset {self.preset!r} "
                    f"has fusion={model.fusion!r}"
                )
            if not 2 <= self.clip_length <= model.cache_window:
                raise ValueError(
                    f"OccupancyTrainConfig.clip_length must be in 2..cache_window={model.cache_window} for the temporal "
                    f"stage, got {self.clip_length}"
                )

    @property
    def total_steps(self) -> int:
        return self.prior_steps + self.semantic_steps + self.monocular_steps + self.temporal_steps

    def model_config(self) -> GPOccConfig:
        return preset(self.preset, **dict(self.model_overrides or {}))

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["loss"] = dataclasses.asdict(self.loss)
        d["prior_data_dirs"] = list(self.prior_data_dirs)
        if d["loss"]["class_weights"] is not None:
            d["loss"]["class_weights"] = list(d["loss"]["class_weights"])
        d["model_overrides"] = None if self.model_overrides is None else dict(self.model_overrides)
        for k, v in list(d["model_overrides"].items() if d["model_overrides"] else []):
            d["model_overrides"][k] = list(v) if isinstance(v, tuple) else v
        return d

    @classmethod
    def added_field_defaults(cls) -> dict[str, Any]:
        """The defaults of the fields older training states lack (so that those states still resume)."""
        return {name: getattr(cls, name) for name in _FIELDS_ADDED_SINCE_FIRST_STATE}

    def stage_of(self, step: int) -> tuple[str, int, int]:
        """``(stage name, step within the stage, stage length)`` of global step ``step`` (0-based).

        The stages run in the order "prior", "semantic", "monocular", "temporal" (empty ones are skipped).
        """
        if step < self.prior_steps:
            return "prior", step, self.prior_steps
        step -= self.prior_steps
        if step < self.semantic_steps:
            return "semantic", step, self.semantic_steps
        step -= self.semantic_steps
        if step < self.monocular_steps:
            return "monocular", step, self.monocular_steps
        return "temporal", step - self.monocular_steps, self.temporal_steps
