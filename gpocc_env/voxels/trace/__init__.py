"""The frame trace: which scene-grid voxels and floor cells the env's frames observed.

One concept, two tracers side by side: :mod:`.gl` (a compute shader run right after each draw, the
env's default) and :mod:`.reference` (numpy, the reference the tests hold the GL one to), both
:class:`~.spec.VoxelTrace`; :mod:`.raycast` traces one depth frame (hits and free space).
"""

from gpocc_env.voxels.trace.raycast import FrameVoxels, RayCastConfig, cast_frame, flat_voxel_index
from gpocc_env.voxels.trace.reference import NumpyVoxelTrace, assign_by_priority
from gpocc_env.voxels.trace.spec import TRACE_LABEL_SOURCES, TraceLabelSource, TraceSpec, VoxelTrace

__all__ = [
    "TRACE_LABEL_SOURCES",
    "FrameVoxels",
    "NumpyVoxelTrace",
    "RayCastConfig",
    "TraceLabelSource",
    "TraceSpec",
    "VoxelTrace",
    "assign_by_priority",
    "cast_frame",
    "flat_voxel_index",
]
