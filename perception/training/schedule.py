"""Learning-rate schedule and the step-indexed, rank-sharded data order.

- :func:`lr_factor`: linear warm-up then cosine decay, per stage (paper "Implementation Details").
- :func:`batch_indices`: which data set items rank ``r`` of ``W`` processes trains on at a step.
  The order is a function of (seed, stage, epoch) alone: epoch ``e`` of a stage is one permutation
  ``rng([seed, stage, e]).permutation(N)``, cut into global batches of ``batch_size * W`` items,
  each rank taking its own ``batch_size`` slice (what ``DistributedSampler`` does, made a pure
  function of the step). Resuming at step ``s`` therefore reads exactly the batches an uninterrupted
  run would, with no sampler state to save.
"""

from __future__ import annotations

import math

import numpy as np


def last_step_of_run(total_steps: int, step: int, max_steps_this_run: int | None) -> int:
    """The step a (resumed) run stops at: the schedule's end, or ``max_steps_this_run`` from ``step``."""
    return total_steps if max_steps_this_run is None else min(total_steps, step + max_steps_this_run)


def lr_factor(step: int, stage_length: int, warmup: int, min_ratio: float) -> float:
    """Multiplier of the peak lr at ``step`` (0-based) of a stage of ``stage_length`` steps."""
    if stage_length <= 0:
        raise ValueError(f"lr_factor: stage_length must be positive, got {stage_length}")
    warmup = min(warmup, stage_length - 1)
    if step < warmup:
        return (step + 1) / (warmup + 1)
    span = max(stage_length - warmup, 1)
    progress = min((step - warmup) / span, 1.0)
    return min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))


def batch_indices(
    step: int, num_items: int, batch_size: int, world_size: int, rank: int, seed: int, stage: int
) -> list[int]:
    """Item indices of rank ``rank`` at ``step`` (0-based, within the stage); see the module docstring."""
    if num_items < 1:
        raise ValueError("batch_indices: the data set is empty")
    if not 0 <= rank < world_size:
        raise ValueError(f"batch_indices: rank {rank} outside 0..{world_size - 1}")
    global_batch = batch_size * world_size
    per_epoch = max(num_items // global_batch, 1)
    epoch, within = divmod(step, per_epoch)
    perm = np.random.default_rng([seed, stage, epoch]).permutation(num_items)
    if num_items < global_batch:  # tiny data sets: repeat the permutation to fill one batch
        perm = np.resize(perm, global_batch)
    start = within * global_batch + rank * batch_size
    return [int(i) for i in perm[start : start + batch_size]]
