"""A tiny random mapper and synthetic posed frames shared by the mapping tests (fast on a CPU)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from gpocc_env.core.camera import CameraIntrinsics, pose_from_yaw_pitch
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.mappers.protocol import Frame
from perception.checkpoints import save_checkpoint
from perception.mapping import GPOccMapper
from perception.models import GPOccModel, preset

SMALL = {"feature_dim": 16, "backbone_widths": (8, 16, 16, 16), "head_hidden": 16, "fusion_heads": 2}
SCENE = VoxelGridSpec(origin=np.array([-0.5, -1.5, 0.0]), voxel_size=0.16, shape=(24, 20, 16))


def make_frames(step: int, size: int = 32, cameras: int = 2) -> list[Frame]:
    """The rig's frames at ``step``: random images, flat depth 1.5 m, the rig moving along +x."""
    gen = np.random.default_rng(step)
    intr = CameraIntrinsics.from_hfov(90.0, size, size)
    out = []
    for cam in range(cameras):
        pose = pose_from_yaw_pitch(np.array([0.2 * step, 0.0, 1.2]), yaw=0.4 * cam - 0.2, pitch=-0.2)
        rgb = gen.integers(0, 256, (size, size, 3), dtype=np.uint8)
        depth = np.full((size, size), 1.5, dtype=np.float32)
        out.append(Frame(rgb, depth, intr, pose, camera_index=cam, timestep=step))
    return out[::-1]  # the mapper orders the rig by camera_index itself


def make_mapper(
    tmp_path: Path, name: str = "gpocc_pp", mapper_kwargs: dict | None = None, **overrides
) -> GPOccMapper:
    """A mapper running a randomly initialised small model (seeded), through a saved checkpoint.

    Args:
        tmp_path: Where the checkpoint is written.
        name: Model preset; ``overrides`` change its fields (on top of :data:`SMALL`).
        mapper_kwargs: :class:`~perception.mapping.GPOccMapperConfig` fields.
    """
    torch.manual_seed(0)
    path = save_checkpoint(tmp_path / f"{name}.pt", GPOccModel(preset(name, **{**SMALL, **overrides})))
    return GPOccMapper.from_checkpoint(path, **(mapper_kwargs or {}))
