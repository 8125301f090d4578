"""Conventions shared by every package: classes, voxel grids, cameras and frames (docs/architecture.md)."""

from gpocc_env.core.camera import CameraIntrinsics, opencv_to_opengl_pose, pixel_rays
from gpocc_env.core.classes import (
    CLASS_COLORS,
    CLASS_NAMES,
    EMPTY,
    IGNORE,
    NUM_CLASSES,
    NUM_SEMANTIC_CLASSES,
    ClassId,
)
from gpocc_env.core.grid import VoxelGridSpec, local_grid_for_pose

__all__ = [
    "CLASS_COLORS",
    "CLASS_NAMES",
    "EMPTY",
    "IGNORE",
    "NUM_CLASSES",
    "NUM_SEMANTIC_CLASSES",
    "CameraIntrinsics",
    "ClassId",
    "VoxelGridSpec",
    "local_grid_for_pose",
    "opencv_to_opengl_pose",
    "pixel_rays",
]
