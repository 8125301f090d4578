"""Semantic 3D Gaussians: the container and quaternion helpers."""

from perception.gaussians.gaussians import DEFAULT_PRUNE_TAU, NUM_SEMANTIC_CLASSES, Gaussians
from perception.gaussians.quaternions import (
    align_signs,
    normalize,
    quat_multiply,
    quat_to_rotmat,
    rotmat_to_quat,
)

__all__ = [
    "DEFAULT_PRUNE_TAU",
    "NUM_SEMANTIC_CLASSES",
    "Gaussians",
    "align_signs",
    "normalize",
    "quat_multiply",
    "quat_to_rotmat",
    "rotmat_to_quat",
]
