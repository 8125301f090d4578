"""The training loop: ``train(config) -> model checkpoint path`` (single process or DDP under torchrun).

Per step: the stage's batch (:func:`~perception.training.schedule.batch_indices`), the paper's
objective (:func:`perception.losses.total_loss` on the frustum voxels + depth), backward, gradient
clipping, AdamW, and the lr of :func:`~perception.training.schedule.lr_factor`.

- Stage 0 ("prior", optional): the geometry prior alone on the depth Huber loss, ``prior_batch_size``
  frames per step, each mirrored left-right with probability 1/2 (image, depth and the principal
  point; seeded by step, so a resumed run draws the same flips). It stands in for the pretraining of
  the paper's priors (sec:ray) and costs milliseconds per frame, the full model's splat ~0.5 s.
- Stage "semantic" (optional, our addition): the Gaussians' class logits alone on the per-pixel
  class target, ``semantic_batch_size`` frames per step, mirrored as in stage 0, no splat
  (:class:`~perception.training.steps.SemanticStep`); peak lr ``semantic_lr``, the prior's group at
  ``prior_lr_scale`` of it as in the occupancy stages.
- Stage 1 ("monocular"): each item is one frame (T = 1).
- ``freeze_prior``: the occupancy stages keep the prior fixed (no autograd graph through it, so a
  step also costs less), the stage-0 prior used as a fixed feature extractor.
- ``prior_lr_scale`` < 1: the prior is its own AdamW parameter group, whose lr in the occupancy
  stages is that fraction of the heads' (in stage 0 both groups follow ``prior_lr``).
- Stage 2 ("temporal", GPOcc++): each item is a clip; its first ``clip_length - 1`` frames run in
  chronological order without gradients, their fusion keys / values cached, and the last frame
  attends to that cache (paper "Implementation Details": "features from previous frames are
  cached and fed to the current frame"); the loss is the last frame's.

Rank 0 writes TensorBoard scalars, the tqdm bar, ``train_state.pt`` and ``model.pt``.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import ConcatDataset
from tqdm import tqdm

from perception.checkpoints import load_checkpoint, save_checkpoint
from perception.data import ClipDataset, FrameDataset, PriorFrameDataset
from perception.models import GPOccModel
from perception.training.config import OccupancyTrainConfig
from perception.training.distributed import DistInfo, all_reduce_mean, barrier, init_distributed
from perception.training.schedule import batch_indices, last_step_of_run, lr_factor
from perception.training.state import STATE_NAME, load_state, restore_rng, save_state
from perception.training.steps import PriorStep, SemanticStep, TrainingStep, mirror_frames

logger = logging.getLogger(__name__)

MODEL_NAME = "model.pt"
_STAGE_IDS = {"monocular": 0, "temporal": 1, "prior": 2, "semantic": 3}
# The stages that train on single frames, mirrored left-right at random, at their own batch size.
_FRAME_STAGES = ("prior", "semantic")


def _collate(items: list[dict[str, Tensor]], device: torch.device) -> dict[str, Tensor]:
    out = {k: torch.stack([it[k] for it in items]) for k in items[0]}
    return {k: (v if k == "local_grid_to_world" else v.to(device)) for k, v in out.items()}


class Trainer:
    """A training run (see the module docstring); :meth:`run` trains and returns the model checkpoint."""

    def __init__(self, config: OccupancyTrainConfig) -> None:
        self.config = config
        if config.num_threads:
            torch.set_num_threads(config.num_threads)
        self.dist: DistInfo = init_distributed(config.device)
        self.out_dir = Path(config.out_dir)
        torch.manual_seed(config.seed)  # identical initial weights on every rank
        self.model = GPOccModel(config.model_config()).to(self.dist.device)
        # The mapper rule calibrated for the init checkpoint's weights (its ``mapper_defaults``) is
        # carried into this run's model.pt: the closest rule there is until it is calibrated again
        # for the new weights (benchmarks/embodied_calibration.py); without it the mapper would fall
        # back to the plain argmax.
        self.inherited_rule: dict[str, Any] = {}
        self.fresh_modules: list[str] = []
        if config.init_checkpoint:
            try:
                init = load_checkpoint(config.init_checkpoint)
                fresh = self.model.warm_start(init.model.state_dict())
            except ValueError as exc:
                raise ValueError(
                    f"OccupancyTrainConfig.init_checkpoint {config.init_checkpoint}: {exc}"
                ) from exc
            self.fresh_modules = fresh
            if fresh:
                logger.info(
                    "%s lacks %s: they start fresh (fusion, offsets, geometry as identities; a depth "
                    "network at its initial weights)",
                    config.init_checkpoint,
                    fresh,
                )
            self.inherited_rule = dict(init.mapper_defaults)
            if self.inherited_rule:
                logger.info(
                    "model.pt carries the mapper rule of %s (%s); calibrate it again for the new weights",
                    config.init_checkpoint,
                    self.inherited_rule,
                )
        self.model.train()
        if config.freeze_prior:  # before DDP and AdamW: both see the trainable parameters only
            self.model.prior.requires_grad_(False)
        self.trainable: list[nn.Parameter] = [p for p in self.model.parameters() if p.requires_grad]
        groups, self.lr_scales = self._param_groups()
        self.optimizer = torch.optim.AdamW(groups, lr=config.lr, weight_decay=config.weight_decay)
        self.step = 0
        state_path = self.out_dir / STATE_NAME
        if config.resume and state_path.is_file():
            payload = load_state(
                state_path, config.to_dict(), added_defaults=OccupancyTrainConfig.added_field_defaults()
            )
            self.model.load_state_dict(payload["model"])
            self.optimizer.load_state_dict(payload["optimizer"])
            restore_rng(payload)
            self.step = int(payload["step"])
            logger.info("resumed %s at step %d", state_path, self.step)
        self.step_module: nn.Module = TrainingStep(self.model, config.loss)
        self.prior_module: nn.Module = PriorStep(self.model, config.loss)
        self.semantic_module: nn.Module = SemanticStep(self.model, config.loss)
        if self.dist.distributed:
            ids = [self.dist.device.index] if self.dist.device.type == "cuda" else None
            self.step_module = DistributedDataParallel(self.step_module, device_ids=ids)
            if config.prior_steps:  # its own DDP wrapper: stage 0 leaves the heads without gradients
                self.prior_module = DistributedDataParallel(self.prior_module, device_ids=ids)
            if config.semantic_steps:  # the offsets, opacities and scales get no gradient there
                self.semantic_module = DistributedDataParallel(
                    self.semantic_module, device_ids=ids, find_unused_parameters=True
                )
        self.datasets: dict[str, Any] = {"monocular": FrameDataset(config.data_dir)}
        if config.semantic_steps:  # the same frames (with their class images), in their own order
            self.datasets["semantic"] = self.datasets["monocular"]
        if config.prior_steps:  # the monocular frames, same order, RGB-D only and kept in memory
            frames = [PriorFrameDataset(d) for d in (config.data_dir, *config.prior_data_dirs)]
            self.datasets["prior"] = frames[0] if len(frames) == 1 else ConcatDataset(frames)
        if config.temporal_steps:
            self.datasets["temporal"] = ClipDataset(config.data_dir, clip_length=config.clip_length, stride=1)
        self.writer = self._writer() if self.dist.is_main else None

    def _param_groups(self) -> tuple[list[dict[str, Any]], list[float]]:
        """AdamW's groups and each group's lr factor in the occupancy stages.

        One group unless ``prior_lr_scale`` < 1 (so that states written before the option existed,
        with one group, still resume); then the heads first, the prior second; the fresh modules
        (``fresh_lr_scale`` != 1 and a warm start that added some) come last. The factors live
        outside the groups because a resumed optimiser takes its groups from the saved state.
        """
        scale, fresh_scale = self.config.prior_lr_scale, self.config.fresh_lr_scale
        fresh = (
            {id(p) for name in self.fresh_modules for p in self.model.get_submodule(name).parameters()}
            if fresh_scale != 1
            else set()
        )
        prior = {id(p) for p in self.model.prior.parameters()} if scale != 1 else set()
        rest = [p for p in self.trainable if id(p) not in prior and id(p) not in fresh]
        groups, scales = [{"params": rest}], [1.0]
        if prior:
            groups.append({"params": [p for p in self.trainable if id(p) in prior and id(p) not in fresh]})
            scales.append(scale)
        if fresh:  # last, so that a state of the two groups above still resumes without it
            groups.append({"params": [p for p in self.trainable if id(p) in fresh]})
            scales.append(fresh_scale)
        return groups, scales

    def _writer(self) -> Any:
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:  # tensorboard is an optional extra
            logger.warning("tensorboard is not installed: no TensorBoard logs (pip install tensorboard)")
            return None
        return SummaryWriter(str(self.out_dir / "tb"), purge_step=self.step)

    # --- one step -------------------------------------------------------------------------------
    def _batch(self, stage: str, stage_step: int) -> dict[str, Tensor]:
        ds = self.datasets[stage]
        c = self.config
        size = {"prior": c.prior_batch_size, "semantic": c.semantic_batch_size}.get(stage, c.batch_size)
        idx = batch_indices(
            stage_step, len(ds), size, self.dist.world_size, self.dist.rank, c.seed, _STAGE_IDS[stage]
        )
        batch = _collate([ds[i] for i in idx], self.dist.device)
        if stage in _FRAME_STAGES:
            # Seeded by step (a resumed run draws the same flips); the semantic stage's own stream.
            offset = 0 if stage == "prior" else 10**15
            gen = torch.Generator().manual_seed(
                (c.seed * 1_000_003 + self.dist.rank) * 1_000_033 + stage_step + offset
            )
            batch = mirror_frames(batch, (torch.rand(len(idx), generator=gen) < 0.5).to(self.dist.device))
        return batch

    def train_step(self) -> dict[str, float]:
        c = self.config
        stage, stage_step, stage_len = c.stage_of(self.step)
        peak = {"prior": c.prior_lr, "semantic": c.semantic_lr}.get(stage) or c.lr
        lr = peak * lr_factor(stage_step, stage_len, c.warmup_steps, c.min_lr_ratio)
        for group, scale in zip(self.optimizer.param_groups, self.lr_scales, strict=True):
            group["lr"] = lr if stage == "prior" else lr * scale
        batch = self._batch(stage, stage_step)
        if stage == "prior":
            loss, terms = self.prior_module(batch)
        elif stage == "semantic":
            loss, terms = self.semantic_module(batch)
        else:
            loss, terms = self.step_module(batch, temporal=stage == "temporal")
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.trainable, c.grad_clip)
        self.optimizer.step()
        self.step += 1
        logs = {k: float(all_reduce_mean(v, self.dist)) for k, v in terms.items()}
        logs.update(lr=lr, grad_norm=float(grad_norm))
        if c.prior_lr_scale != 1:
            logs["lr_prior"] = self.optimizer.param_groups[1]["lr"]
        return logs

    # --- the run --------------------------------------------------------------------------------
    def save(self) -> Path:
        """Write ``train_state.pt`` and ``model.pt`` (rank 0); returns the model checkpoint's path."""
        path = self.out_dir / MODEL_NAME
        if self.dist.is_main:
            save_state(
                self.out_dir / STATE_NAME, self.step, self.config.to_dict(), self.model, self.optimizer
            )
            extra: dict[str, Any] = {"step": self.step, "train_config": self.config.to_dict()}
            if self.inherited_rule:
                extra["mapper_defaults_from"] = self.config.init_checkpoint
            save_checkpoint(path, self.model, extra=extra, mapper_defaults=self.inherited_rule)
        barrier(self.dist)
        return path

    def run(self) -> Path:
        c = self.config
        end = last_step_of_run(c.total_steps, self.step, c.max_steps_this_run)
        bar = tqdm(
            total=c.total_steps,
            initial=self.step,
            desc=f"train {c.preset}",
            disable=not (c.progress and self.dist.is_main),
        )
        t0, s0 = time.perf_counter(), self.step
        try:
            while self.step < end:
                logs = self.train_step()
                bar.update(1)
                bar.set_postfix(loss=f"{logs['total']:.3f}", stage=c.stage_of(self.step - 1)[0][:4])
                if self.writer is not None and (self.step % c.log_every == 0 or self.step == end):
                    for k, v in logs.items():
                        self.writer.add_scalar(f"train/{k}", v, self.step)
                    self.writer.add_scalar(
                        "train/steps_per_s", (self.step - s0) / max(time.perf_counter() - t0, 1e-9), self.step
                    )
                if self.step % c.checkpoint_every == 0 and self.step < end:
                    self.save()
        finally:
            bar.close()
        path = self.save()
        if self.writer is not None:
            self.writer.close()
        logger.info("trained %s to step %d in %.1f s", c.preset, self.step, time.perf_counter() - t0)
        return path


def train(config: OccupancyTrainConfig) -> Path:
    """Train (or resume) the run ``config`` describes; returns the path of its ``model.pt`` checkpoint."""
    return Trainer(config).run()
