"""Torch data sets over a built data set folder: monocular frames, clips of frames, whole sequences.

- :class:`FrameDataset` (Occ-ScanNet, monocular protocol / stage-1 training): one frame per item.
- :class:`PriorFrameDataset` (stage-0 training of the prior): the same frames, RGB-D only, every
  decoded sequence kept in memory.
- :class:`ClipDataset` (stage-2 temporal training): ``T`` consecutive frames of a sequence per item.
- :class:`SequenceDataset` (EmbodiedOcc-ScanNet, embodied protocol): a whole sequence with its scene
  grid, scene labels and the per-frame observed masks.

Items are dicts of tensors with a leading time axis (``T = 1`` for frames), so one collate serves
all training batches. Decoded sequences are kept in a small per-process LRU cache (a sequence is
read from its shard once for all its frames).
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from gpocc_env.core.grid import LOCAL_GRID_SHAPE, VOXEL_SIZE, VoxelGridSpec
from perception.data.sequence import grid_from_transform, unpack_mask
from perception.data.shards import DatasetError, read_manifest, read_sequence

FRAME_KEYS: tuple[str, ...] = (
    "rgb",
    "depth",
    "intrinsics",
    "cam_to_world",
    "local_grid_to_world",
    "local_labels",
    "frustum_bits",
    "labels",
)


class _ShardIndex:
    """Where each sequence lives, plus an LRU cache of decoded sequences (``cache_size=None``: keep all)."""

    def __init__(self, root: str | Path, cache_size: int | None = 4) -> None:
        self.root = Path(root)
        self.manifest = read_manifest(self.root)
        self.config = self.manifest["config"]
        self.frames = int(self.config["frames_per_sequence"])
        self.shard_of: dict[int, Path] = {}
        for entry in self.manifest["shards"]:
            for s in entry["sequences"]:
                self.shard_of[int(s)] = self.root / entry["file"]
        self.sequences = sorted(self.shard_of)
        if not self.sequences:
            raise DatasetError(f"data set {self.root} has no sequences")
        self._cache: OrderedDict[tuple[int, tuple[str, ...] | None], dict[str, np.ndarray]] = OrderedDict()
        self._cache_size = cache_size

    def load(self, sequence: int, keys: tuple[str, ...] | None) -> dict[str, np.ndarray]:
        key = (sequence, keys)
        hit = self._cache.get(key)
        if hit is None:
            hit = read_sequence(self.shard_of[sequence], sequence, keys)
            self._cache[key] = hit
            while self._cache_size is not None and len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        return hit


def rgbd_to_tensors(arrays: dict[str, np.ndarray], frames: slice) -> dict[str, torch.Tensor]:
    """``images``, ``depth`` and ``intrinsics`` of ``frames`` of a decoded sequence (time axis kept)."""
    rgb = torch.from_numpy(arrays["rgb"][frames].copy())
    return {
        "images": rgb.permute(0, 3, 1, 2).float() / 255.0,  # [T, 3, H, W] in [0, 1]
        "depth": torch.from_numpy(arrays["depth"][frames].copy()),  # [T, H, W] z-depth, metres
        "intrinsics": torch.from_numpy(arrays["intrinsics"][frames].copy()),  # [T, 3, 3]
    }


def frames_to_tensors(arrays: dict[str, np.ndarray], frames: slice) -> dict[str, torch.Tensor]:
    """Model-ready tensors of ``frames`` of a decoded sequence (leading time axis kept)."""
    out = rgbd_to_tensors(arrays, frames)
    t = out["images"].shape[0]
    frustum = unpack_mask(arrays["frustum_bits"][frames], LOCAL_GRID_SHAPE)
    return {
        **out,
        "cam_to_world": torch.from_numpy(arrays["cam_to_world"][frames].copy()),  # [T, 4, 4] world
        "local_grid_to_world": torch.from_numpy(arrays["local_grid_to_world"][frames].copy()),  # [T, 4, 4]
        "local_labels": torch.from_numpy(arrays["local_labels"][frames].copy()),  # [T, 60, 60, 36] uint8
        "frustum": torch.from_numpy(frustum.reshape(t, *LOCAL_GRID_SHAPE)),  # [T, 60, 60, 36] bool
        "labels": torch.from_numpy(arrays["labels"][frames].copy()),  # [T, H, W] uint8 rendered class ids
    }


def local_grids_of(batch: dict[str, torch.Tensor]) -> list[list[VoxelGridSpec]]:
    """``[B][T]`` local grid specs of a collated batch (from ``local_grid_to_world [B, T, 4, 4]``)."""
    g2w = batch["local_grid_to_world"].detach().cpu().double().numpy()
    return [[grid_from_transform(m, LOCAL_GRID_SHAPE, VOXEL_SIZE) for m in row] for row in g2w]


class ClipDataset(Dataset):
    """Clips of ``clip_length`` consecutive frames (non-overlapping windows ``stride`` apart).

    Args:
        root: Data set folder (with ``manifest.json``).
        clip_length: Frames per item (1 = monocular frames).
        stride: Frames between the starts of two clips of a sequence (default ``clip_length``).
    """

    def __init__(self, root: str | Path, clip_length: int = 1, stride: int | None = None) -> None:
        self.index = _ShardIndex(root)
        if not 1 <= clip_length <= self.index.frames:
            raise ValueError(
                f"ClipDataset: clip_length must be in 1..{self.index.frames} (frames per sequence), got {clip_length}"
            )
        stride = clip_length if stride is None else stride
        if stride < 1:
            raise ValueError(f"ClipDataset: stride must be >= 1, got {stride}")
        self.clip_length = clip_length
        starts = range(0, self.index.frames - clip_length + 1, stride)
        self.items = [(s, f) for s in self.index.sequences for f in starts]

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        sequence, start = self.items[i]
        arrays = self.index.load(sequence, FRAME_KEYS)
        return frames_to_tensors(arrays, slice(start, start + self.clip_length))


class FrameDataset(ClipDataset):
    """Single frames (the monocular Occ-ScanNet setting); items have ``T = 1``."""

    def __init__(self, root: str | Path) -> None:
        super().__init__(root, clip_length=1)


PRIOR_KEYS: tuple[str, ...] = ("rgb", "depth", "intrinsics", "cam_to_world")


class PriorFrameDataset(Dataset):
    """:class:`FrameDataset`'s frames, in the same order, with only ``images``, ``depth``, ``intrinsics``, ``cam_to_world``.

    Stage 0 draws its frames at random over the whole set, and decoding a whole sequence for every
    drawn frame (the small LRU cache rarely hits) dominated its step. Here each sequence's RGB-D is
    decoded once and kept: about 114 KB per 128 x 128 frame, 1.6 GB for 14,400 frames.
    """

    def __init__(self, root: str | Path) -> None:
        self.index = _ShardIndex(root, cache_size=None)
        self.items = [(s, f) for s in self.index.sequences for f in range(self.index.frames)]

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        sequence, frame = self.items[i]
        arrays = self.index.load(sequence, PRIOR_KEYS)
        item = rgbd_to_tensors(arrays, slice(frame, frame + 1))
        item["cam_to_world"] = torch.from_numpy(arrays["cam_to_world"][frame : frame + 1].copy())  # [1, 4, 4]
        return item


class SequenceDataset(Dataset):
    """Whole sequences with the scene grid (the embodied EmbodiedOcc-ScanNet setting).

    Items: the frame tensors of :func:`frames_to_tensors` over all ``T`` frames plus ``scene_grid``
    (a :class:`VoxelGridSpec`), ``scene_labels [X, Y, Z]`` uint8, ``labels [T, H, W]`` uint8 rendered ids, ``observed [T, X, Y, Z]`` bool and
    ``scene_index``.
    """

    def __init__(self, root: str | Path) -> None:
        self.index = _ShardIndex(root, cache_size=1)

    def __len__(self) -> int:
        return len(self.index.sequences)

    def __getitem__(self, i: int) -> dict[str, Any]:
        arrays = self.index.load(self.index.sequences[i], None)
        item: dict[str, Any] = frames_to_tensors(arrays, slice(None))
        shape = tuple(int(s) for s in arrays["scene_shape"])
        item["scene_grid"] = grid_from_transform(arrays["scene_grid_to_world"], shape, VOXEL_SIZE)  # type: ignore[arg-type]
        item["scene_labels"] = arrays["scene_labels"]
        item["labels"] = arrays["labels"]  # [T, H, W] rendered class ids (oracle baseline only)
        item["observed"] = unpack_mask(arrays["observed_bits"], shape)
        item["scene_index"] = int(arrays["scene_index"].reshape(-1)[0])
        return item
