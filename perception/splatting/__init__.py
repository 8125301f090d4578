"""Gaussian-to-occupancy splatting (paper sec:gs2occ): sparse op, dense reference, config."""

from perception.splatting.config import DEFAULT_SPLAT_CONFIG, SplatConfig
from perception.splatting.dense import gaussians_to_occupancy_dense
from perception.splatting.fields import (
    NUM_OUTPUT_CLASSES,
    check_occupancy_threshold,
    compose_probabilities,
    labels_from_probabilities,
)
from perception.splatting.splat import gaussians_to_occupancy, splat_fields

__all__ = [
    "DEFAULT_SPLAT_CONFIG",
    "NUM_OUTPUT_CLASSES",
    "SplatConfig",
    "check_occupancy_threshold",
    "compose_probabilities",
    "gaussians_to_occupancy",
    "gaussians_to_occupancy_dense",
    "labels_from_probabilities",
    "splat_fields",
]
