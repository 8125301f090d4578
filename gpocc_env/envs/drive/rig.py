"""The nuScenes surround camera rig: six cameras round the ego vehicle.

Yaw offsets (degrees, CCW from the vehicle's forward axis, seen from above) and horizontal fields
of view of the nuScenes sensor setup: front 0, front-left +55, front-right -55, back 180, back-left
+110, back-right -110; 70 deg for every camera except the back one, 110 deg (the nuScenes sensor
description: six Basler cameras at 1600 x 900, 70 deg FOV, the rear one 110 deg; the yaw offsets are
the rounded calibrated headings used by public nuScenes-style rigs). Mount height 1.55 m above the
ground (the calibrated cameras sit at 1.5-1.6 m). Images keep square pixels; the default 176 x 96
is close to nuScenes' 16:9.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gpocc_env.core.camera import pose_from_yaw_pitch


@dataclass(frozen=True)
class RigCamera:
    """One camera of the rig: nuScenes channel name, yaw offset and horizontal field of view (degrees)."""

    name: str
    yaw_deg: float
    hfov_deg: float


NUSCENES_RIG: tuple[RigCamera, ...] = (
    RigCamera("CAM_FRONT", 0.0, 70.0),
    RigCamera("CAM_FRONT_LEFT", 55.0, 70.0),
    RigCamera("CAM_FRONT_RIGHT", -55.0, 70.0),
    RigCamera("CAM_BACK", 180.0, 110.0),
    RigCamera("CAM_BACK_LEFT", 110.0, 70.0),
    RigCamera("CAM_BACK_RIGHT", -110.0, 70.0),
)
CAMERA_HEIGHT_M: float = 1.55


def camera_poses(
    x: float, y: float, yaw: float, rig: tuple[RigCamera, ...] = NUSCENES_RIG, height: float = CAMERA_HEIGHT_M
) -> list[np.ndarray]:
    """``[4, 4]`` OpenCV camera-to-world poses of the rig on an ego vehicle at world ``(x, y)``, heading ``yaw``.

    The cameras sit on the vehicle's vertical axis at ``height`` (their few-decimetre offsets on the
    roof are below the 0.5 m voxel), level.
    """
    position = np.array([x, y, height])
    return [pose_from_yaw_pitch(position, yaw + math.radians(cam.yaw_deg)) for cam in rig]
