"""Mappers: the mapper base class and protocol, the oracle mappers and the registry the envs build them from."""

from gpocc_env.mappers.base import MapperBase, ProtocolMapper, labels_from_probs
from gpocc_env.mappers.oracle import OracleMapper, OracleMapperConfig
from gpocc_env.mappers.protocol import Frame, Mapper, occupancy_labels
from gpocc_env.mappers.registry import make_mapper, mapper_names, register_mapper
from gpocc_env.voxels.trace import FrameVoxels, RayCastConfig, cast_frame

__all__ = [
    "Frame",
    "FrameVoxels",
    "Mapper",
    "MapperBase",
    "OracleMapper",
    "OracleMapperConfig",
    "ProtocolMapper",
    "RayCastConfig",
    "cast_frame",
    "labels_from_probs",
    "make_mapper",
    "mapper_names",
    "occupancy_labels",
    "register_mapper",
]
