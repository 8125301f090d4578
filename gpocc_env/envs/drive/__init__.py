"""``GPOcc/Drive-v0``: surround-view driving through procedural streets, scored on ego-grid occupancy."""

from gpocc_env.envs.drive.config import DriveConfig, DriveRewardConfig, SurroundCameraConfig, VehicleConfig
from gpocc_env.envs.drive.rig import NUSCENES_RIG, RigCamera, camera_poses

__all__ = [
    "NUSCENES_RIG",
    "DriveConfig",
    "DriveRewardConfig",
    "RigCamera",
    "SurroundCameraConfig",
    "VehicleConfig",
    "camera_poses",
]
