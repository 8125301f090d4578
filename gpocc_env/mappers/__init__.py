"""Mappers: the perception protocol, the oracle mapper and the factory the env uses."""

from gpocc_env.mappers.factory import MAPPER_NAMES, make_mapper
from gpocc_env.mappers.oracle import OracleMapper, OracleMapperConfig
from gpocc_env.mappers.protocol import Frame, Mapper, labels_from_probs, occupancy_labels
from gpocc_env.mappers.raycast import FrameVoxels, RayCastConfig, cast_frame

__all__ = [
    "MAPPER_NAMES",
    "Frame",
    "FrameVoxels",
    "Mapper",
    "OracleMapper",
    "OracleMapperConfig",
    "RayCastConfig",
    "cast_frame",
    "labels_from_probs",
    "make_mapper",
    "occupancy_labels",
]
