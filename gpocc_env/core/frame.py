"""One posed camera frame: what the env hands to its tracer and its mapper each step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gpocc_env.core.camera import CameraIntrinsics


@dataclass(frozen=True)
class Frame:
    """One posed camera frame.

    Attributes:
        rgb: ``[H, W, 3]`` uint8.
        depth: ``[H, W]`` float32 z-depth, metres, 0 = no hit.
        intrinsics: The camera's pinhole intrinsics (pixels).
        cam_to_world: ``[4, 4]`` OpenCV camera-to-world pose (world: z up, metres).
        labels: ``[H, W]`` uint8 class ids of the rendered surface (ground truth; only the oracle
            mapper may read it), or None.
        camera_index: Which camera of the rig took the frame (0 for a single camera).
        timestep: Env step at which the frame was taken (0 after reset).
    """

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: CameraIntrinsics
    cam_to_world: np.ndarray
    labels: np.ndarray | None = None
    camera_index: int = 0
    timestep: int = 0
