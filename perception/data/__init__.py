"""Data sets from the env: posed frames + Occ-ScanNet local ground truth, 30-frame sequences."""

from __future__ import annotations

from perception.data.build import build_dataset, load_config
from perception.data.config import DatasetConfig
from perception.data.datasets import (
    ClipDataset,
    FrameDataset,
    PriorFrameDataset,
    SequenceDataset,
    frames_to_tensors,
    local_grids_of,
)
from perception.data.sequence import build_sequence, grid_from_transform, unpack_mask
from perception.data.shards import DatasetError, read_manifest, verify_shards

__all__ = [
    "ClipDataset",
    "DatasetConfig",
    "DatasetError",
    "FrameDataset",
    "PriorFrameDataset",
    "SequenceDataset",
    "build_dataset",
    "build_sequence",
    "frames_to_tensors",
    "grid_from_transform",
    "load_config",
    "local_grids_of",
    "read_manifest",
    "unpack_mask",
    "verify_shards",
]
