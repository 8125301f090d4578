"""Clips of surround steps from a drive data set (:mod:`perception.data.drive`) as tensors.

An item is ``clip_length`` consecutive steps of one sequence, each the six views of the rig
(``V`` = 6, the rig's order), resized to ``image_size`` (area averaging for RGB, nearest for depth so
that every depth value stays a rendered one; the intrinsics are scaled to match), and the
ground truth of the clip's last step on its ego grid (the step the loss scores).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import Dataset

from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.scenes.streets.ground_truth import EgoGridConfig
from perception.data.shards import DatasetError, read_manifest, read_sequence

DRIVE_CLIP_KEYS: tuple[str, ...] = (
    "rgb",
    "depth",
    "intrinsics",
    "cam_to_world",
    "ego_grid_to_world",
    "ego_labels",
)


def ego_grid_config(manifest_config: dict) -> EgoGridConfig:
    """The ego grid a drive data set was built on (its manifest's ``ego_grid``)."""
    from gpocc_env.envs.drive.config import EGO_GRID_PRESETS

    name = manifest_config.get("ego_grid", "small")
    if name not in EGO_GRID_PRESETS:
        raise DatasetError(f"drive data set: unknown ego_grid {name!r} in its manifest")
    return EgoGridConfig(shape=EGO_GRID_PRESETS[name])


def ego_grid_spec(
    grid_to_world: np.ndarray, grid: EgoGridConfig
) -> VoxelGridSpec:  # [4, 4] ego grid -> world
    """The ego grid of one step as a :class:`VoxelGridSpec` (corner at the transform's origin)."""
    t = np.asarray(grid_to_world, dtype=np.float64)
    return VoxelGridSpec(t[:3, 3].copy(), grid.voxel_size, grid.shape, t[:3, :3].copy())


def resize_views(
    rgb: torch.Tensor,  # [..., H, W, 3] uint8
    depth: torch.Tensor,  # [..., H, W] z-depth metres
    intrinsics: torch.Tensor,  # [..., 3, 3] pixels
    size: tuple[int, int] | None,  # (width, height) or None to keep
) -> tuple[
    torch.Tensor, torch.Tensor, torch.Tensor
]:  # -> images [..., 3, h, w] in [0, 1], depth [..., h, w], K
    """Images to float CHW at ``size``; depth nearest-sampled at the pixel centres; intrinsics scaled."""
    lead = rgb.shape[:-3]
    h0, w0 = rgb.shape[-3:-1]
    img = rgb.reshape(-1, h0, w0, 3).permute(0, 3, 1, 2).float() / 255.0
    dep = depth.reshape(-1, h0, w0).float()
    k = intrinsics.float().clone()
    if size is not None and (size[0], size[1]) != (w0, h0):
        w, h = size
        img = F.interpolate(img, size=(h, w), mode="area")
        rows = ((torch.arange(h) + 0.5) * h0 / h).long().clamp_max(h0 - 1)
        cols = ((torch.arange(w) + 0.5) * w0 / w).long().clamp_max(w0 - 1)
        dep = dep[:, rows][:, :, cols]
        k[..., 0, :] *= w / w0
        k[..., 1, :] *= h / h0
    return img.reshape(*lead, 3, *img.shape[-2:]), dep.reshape(*lead, *dep.shape[-2:]), k


class DriveClipDataset(Dataset):
    """Every clip of ``clip_length`` consecutive steps of every sequence of a drive data set.

    Args:
        root: The data set folder (its ``manifest.json`` says ``"kind": "drive"``).
        clip_length: Steps per clip (1 = single steps).
        image_size: ``(width, height)`` the views are resized to, or None for the stored size.
        keys: Stored arrays to keep besides :data:`DRIVE_CLIP_KEYS` (``"labels"`` for an oracle).

    Items: ``images [T, V, 3, h, w]``, ``depth [T, V, h, w]``, ``intrinsics [T, V, 3, 3]``,
    ``cam_to_world [T, V, 4, 4]``, ``ego_grid_to_world [4, 4]`` (float64) and ``ego_labels [X, Y, Z]``
    (int64) of the last step.
    """

    def __init__(
        self,
        root: str | Path,
        clip_length: int = 1,
        image_size: tuple[int, int] | None = None,
        keys: tuple[str, ...] = (),
    ) -> None:
        self.root = Path(root)
        manifest = read_manifest(self.root)
        if manifest["config"].get("kind") != "drive":
            raise DatasetError(
                f"{self.root}: not a drive data set (build it with python -m perception.data.drive)"
            )
        if clip_length < 1:
            raise ValueError(f"DriveClipDataset: clip_length must be >= 1, got {clip_length}")
        self.grid = ego_grid_config(manifest["config"])
        self.clip_length, self.image_size = int(clip_length), image_size
        self._seqs: list[dict[str, np.ndarray]] = []
        for entry in manifest["shards"]:
            for s in entry["sequences"]:
                self._seqs.append(read_sequence(self.root / entry["file"], int(s), (*DRIVE_CLIP_KEYS, *keys)))
        self.items = [
            (i, t) for i, seq in enumerate(self._seqs) for t in range(len(seq["rgb"]) - self.clip_length + 1)
        ]
        if not self.items:
            raise DatasetError(f"{self.root}: no sequence has {self.clip_length} steps")

    def __len__(self) -> int:
        return len(self.items)

    @property
    def num_sequences(self) -> int:
        return len(self._seqs)

    def sequence(self, index: int) -> dict[str, np.ndarray]:
        """The raw arrays of sequence ``index`` (:data:`perception.data.drive.DRIVE_SEQUENCE_KEYS`)."""
        return self._seqs[index]

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        s, t = self.items[i]
        seq = self._seqs[s]
        sl = slice(t, t + self.clip_length)
        images, depth, k = resize_views(
            torch.from_numpy(seq["rgb"][sl]),
            torch.from_numpy(seq["depth"][sl]),
            torch.from_numpy(seq["intrinsics"][sl]),
            self.image_size,
        )
        last = t + self.clip_length - 1
        return {
            "images": images,
            "depth": depth,
            "intrinsics": k,
            "cam_to_world": torch.from_numpy(seq["cam_to_world"][sl]).float(),
            "ego_grid_to_world": torch.from_numpy(seq["ego_grid_to_world"][last]),
            "ego_labels": torch.from_numpy(seq["ego_labels"][last].astype(np.int64)),
        }
