"""Ground-truth semantic occupancy: the scene grid, per-pose local grids, frustum and observed masks."""

from gpocc_env.voxels.local_grid import frustum_mask, local_grid_for_pose, observed_mask, sample_local_grid
from gpocc_env.voxels.priority import PRIORITY_ASCENDING, priority_rank
from gpocc_env.voxels.scene_grid import SceneOccupancy, scene_grid_spec, voxelize_scene

__all__ = [
    "PRIORITY_ASCENDING",
    "SceneOccupancy",
    "frustum_mask",
    "local_grid_for_pose",
    "observed_mask",
    "priority_rank",
    "sample_local_grid",
    "scene_grid_spec",
    "voxelize_scene",
]
