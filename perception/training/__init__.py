"""Training of GPOcc / GPOcc++: AdamW + warm-up/cosine, two-stage temporal schedule, DDP, resume."""

from __future__ import annotations

from perception.training.config import OccupancyTrainConfig
from perception.training.loop import Trainer, TrainingStep, train
from perception.training.schedule import batch_indices, lr_factor
from perception.training.state import TrainStateError

__all__ = [
    "OccupancyTrainConfig",
    "TrainStateError",
    "Trainer",
    "TrainingStep",
    "batch_indices",
    "lr_factor",
    "train",
]
