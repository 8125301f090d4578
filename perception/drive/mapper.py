"""The learned surround mapper of ``GPOcc/Drive-v0``: GPOcc++ streaming the six views of each step.

Each :meth:`SurroundGPOccMapper.update` takes the step's six frames, resizes them to the model's
input size, runs them as one multi-view batch through the model with its temporal cache
(:func:`perception.drive.surround.surround_outputs`) and keeps the step's Gaussians (world frame,
all views merged). Queries splat them on the region asked for, normally the step's ego grid
(:func:`perception.splatting.gaussians_to_occupancy`), the per-step setting of SurroundOcc's
protocol that the surround oracle and back-projection mappers follow too; the past steps reach the
map through the fusion cache, not through a Gaussian memory.

The checkpoint's ``extra["surround_mapper_defaults"]`` holds the settings it was trained and
calibrated with (:class:`SurroundGPOccConfig` fields; a training run's ``model.pt`` without them
gives its training image size); explicit arguments win.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gpocc_env.core.classes import OUTDOOR_NUM_CLASSES
from gpocc_env.core.config import StrictConfig
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.mappers.base import MapperBase
from gpocc_env.mappers.protocol import Frame
from perception.checkpoints import load_checkpoint
from perception.drive.dataset import resize_views
from perception.drive.surround import FUSION_USES, FusionUse, merged_gaussians, surround_outputs
from perception.gaussians import Gaussians
from perception.models import GPOccModel
from perception.splatting import gaussians_to_occupancy
from perception.splatting.fields import check_occupancy_threshold, labels_from_probabilities

logger = logging.getLogger(__name__)

DEFAULTS_KEY = "surround_mapper_defaults"  # where a drive checkpoint's extra keeps its mapper settings
DRIVE_CHECKPOINT_NAME = "gpocc_pp_drive.pt"  # the shipped GPOcc++ of the streets (assets/checkpoints/)


@dataclass(frozen=True)
class SurroundGPOccConfig(StrictConfig):
    """Attributes:
    image_size: ``(width, height)`` the views are resized to before the model (None: as rendered).
    fusion: What the fusion sees (:data:`perception.drive.surround.FusionUse`; ``"full"`` is the model).
    occupancy_threshold: None: argmax over the 17 channels (the paper's rule); ``tau``: a voxel is
        occupied when ``1 - p_empty > tau``.
    observed_margin_m: :meth:`SurroundGPOccMapper.observed` reaches this far beyond the predicted range.
    """

    image_size: tuple[int, int] | None = None
    fusion: FusionUse = "full"
    occupancy_threshold: float | None = None
    observed_margin_m: float = 1.0

    def __post_init__(self) -> None:
        if self.image_size is not None:
            size = tuple(int(v) for v in self.image_size)
            if len(size) != 2 or min(size) <= 0 or size[0] % 16 or size[1] % 16:
                raise ValueError(
                    f"SurroundGPOccConfig.image_size must be (width, height), multiples of 16, got {self.image_size!r}"
                )
            object.__setattr__(self, "image_size", size)
        if self.fusion not in FUSION_USES:
            raise ValueError(f"SurroundGPOccConfig.fusion must be one of {FUSION_USES}, got {self.fusion!r}")
        check_occupancy_threshold(self.occupancy_threshold, "SurroundGPOccConfig.occupancy_threshold")
        if not self.observed_margin_m >= 0:
            raise ValueError(
                f"SurroundGPOccConfig.observed_margin_m must be >= 0, got {self.observed_margin_m}"
            )


class SurroundGPOccMapper(MapperBase):
    """GPOcc++ on the surround rig (see the module docstring)."""

    num_classes: int = OUTDOOR_NUM_CLASSES

    def __init__(self, model: GPOccModel, config: SurroundGPOccConfig | None = None) -> None:
        if model.config.class_set != "outdoor":
            raise ValueError(
                "SurroundGPOccMapper: the model must predict the outdoor classes (class_set='outdoor')"
            )
        self.model = model.eval()
        self.config = config or SurroundGPOccConfig()
        self._grid: VoxelGridSpec | None = None
        self._gaussians: Gaussians | None = None  # world frame, the latest step's views merged
        self._views: list[
            tuple[torch.Tensor, torch.Tensor, torch.Tensor]
        ] = []  # (K [3, 3], c2w [4, 4], range)
        self._cache: dict[VoxelGridSpec, np.ndarray] = {}

    @classmethod
    def from_checkpoint(
        cls, path: str | Path, device: str = "cpu", config: SurroundGPOccConfig | None = None, **fields: Any
    ) -> SurroundGPOccMapper:
        """Load a drive checkpoint; its ``surround_mapper_defaults`` fill the fields not given."""
        loaded = load_checkpoint(path, device)
        if config is not None and fields:
            raise ValueError("SurroundGPOccMapper.from_checkpoint: pass config or its fields, not both")
        if config is None:
            defaults = dict(loaded.extra.get(DEFAULTS_KEY) or {})
            trained = loaded.extra.get("drive_train_config") or {}
            if "image_size" not in defaults and trained.get("image_size"):  # a run's model.pt
                defaults["image_size"] = list(trained["image_size"])
            config = SurroundGPOccConfig.from_dict({**defaults, **fields})
        return cls(loaded.model, config)

    # --- the protocol -----------------------------------------------------------------------------
    def reset(self, scene_grid: VoxelGridSpec) -> None:
        self._grid = scene_grid
        self.model.reset_stream()
        self._gaussians, self._views, self._cache = None, [], {}

    def update(self, frames: Sequence[Frame]) -> None:
        if self._grid is None:
            raise RuntimeError("SurroundGPOccMapper.update: call reset(scene_grid) first")
        frames = sorted(frames, key=lambda f: f.camera_index)
        rgb = torch.from_numpy(np.stack([np.asarray(f.rgb) for f in frames]))  # [V, H, W, 3]
        depth = torch.from_numpy(np.stack([np.asarray(f.depth, dtype=np.float32) for f in frames]))
        k = torch.from_numpy(np.stack([f.intrinsics.matrix for f in frames]).astype(np.float32))
        c2w = torch.from_numpy(np.stack([f.cam_to_world for f in frames]).astype(np.float32))
        images, depth, k = resize_views(rgb, depth, k, self.config.image_size)
        with torch.inference_mode():
            out = surround_outputs(
                self.model, images[None], k[None], c2w[None], depth[None], fusion=self.config.fusion
            )
        self._gaussians = merged_gaussians(out)[0]
        self._views = [(k[v], c2w[v], out.depth[0, v]) for v in range(len(frames))]
        self._cache = {}

    def occupancy(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z, 17]`` float32 class probabilities on ``region`` (default: the scene grid)."""
        grid = self._region(region)
        if grid not in self._cache:
            if self._gaussians is None:
                probs = np.zeros((*grid.shape, OUTDOOR_NUM_CLASSES), np.float32)
                probs[..., 0] = 1.0
            else:
                with torch.inference_mode():
                    probs = gaussians_to_occupancy(self._gaussians, grid, self.model.config.splat).numpy()
            self._cache = {grid: probs.astype(np.float32, copy=False)}
        return self._cache[grid]

    def labels(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z]`` uint8 class ids on ``region`` (argmax, or the occupancy threshold)."""
        probs = torch.from_numpy(self.occupancy(region))
        return labels_from_probabilities(probs, self.config.occupancy_threshold).numpy().astype(np.uint8)

    def observed(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z]`` bool: voxel centres some view sees, up to its predicted range + the margin."""
        grid = self._region(region)
        centres = torch.from_numpy(grid.centers().reshape(-1, 3).astype(np.float32))  # [N, 3] world
        seen = torch.zeros(centres.shape[0], dtype=torch.bool)
        for k, c2w, rng in self._views:  # rng: [h, w] range along the ray, 1/4 resolution
            r, t = c2w[:3, :3], c2w[:3, 3]
            cam = (centres - t) @ r  # [N, 3] camera frame (OpenCV)
            z = cam[:, 2]
            h, w = rng.shape
            # the model's input is 4h x 4w pixels (image_size multiples of 16): 1/4-resolution cells
            u = (k[0, 0] * cam[:, 0] / z.clamp_min(1e-6) + k[0, 2]) / 4
            v = (k[1, 1] * cam[:, 1] / z.clamp_min(1e-6) + k[1, 2]) / 4
            ok = (z > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
            ui, vi = u.clamp(0, w - 1).long(), v.clamp(0, h - 1).long()
            dist = cam.norm(dim=-1)
            seen |= ok & (dist <= rng[vi, ui] + self.config.observed_margin_m)
        return seen.reshape(grid.shape).numpy()

    def close(self) -> None:
        self._grid, self._gaussians, self._views, self._cache = None, None, [], {}
        self.model.reset_stream()

    def _region(self, region: VoxelGridSpec | None) -> VoxelGridSpec:
        if self._grid is None:
            raise RuntimeError("SurroundGPOccMapper: call reset(scene_grid) first")
        return self._grid if region is None else region


class LazySurroundGPOccMapper(MapperBase):
    """A :class:`SurroundGPOccMapper` whose checkpoint is read at first use (``reset``), as
    :class:`gpocc_env.mappers.lazy_gpocc.LazyGPOccMapper` does for the indoor mapper (an env built in
    a vector-env parent must not run torch before its workers fork).

    Args:
        checkpoint: The drive checkpoint (checked to exist here).
        **fields: :class:`SurroundGPOccConfig` fields and ``device`` (checked here).
    """

    num_classes: int = OUTDOOR_NUM_CLASSES

    def __init__(self, checkpoint: str | Path, device: str = "cpu", **fields: Any) -> None:
        path = Path(checkpoint)
        if not path.is_file():
            raise FileNotFoundError(f"mapper='gpocc' (Drive-v0): checkpoint {path} does not exist")
        unknown = sorted(set(fields) - set(SurroundGPOccConfig.__dataclass_fields__))
        if unknown:
            raise ValueError(
                f"mapper='gpocc' (Drive-v0): unknown mapper_kwargs {unknown}; valid keys are "
                f"{sorted(['checkpoint', 'device', *SurroundGPOccConfig.__dataclass_fields__])}"
            )
        SurroundGPOccConfig.from_dict(fields)  # invalid values fail now, not at the first reset
        self._args = (path, device, dict(fields))
        self._mapper: SurroundGPOccMapper | None = None

    @property
    def built(self) -> bool:
        return self._mapper is not None

    def build(self) -> SurroundGPOccMapper:
        if self._mapper is None:
            from perception.mapping.lazy import use_one_thread_if_forked

            use_one_thread_if_forked()
            path, device, fields = self._args
            self._mapper = SurroundGPOccMapper.from_checkpoint(path, device, **fields)
        return self._mapper

    def reset(self, scene_grid: VoxelGridSpec) -> None:
        self.build().reset(scene_grid)

    def update(self, frames: Sequence[Frame]) -> None:
        self.build().update(frames)

    def occupancy(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        return self.build().occupancy(region)

    def labels(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        return self.build().labels(region)

    def observed(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        return self.build().observed(region)

    def close(self) -> None:
        if self._mapper is not None:
            self._mapper.close()


def make_surround_gpocc_mapper(
    checkpoint: str | Path | None = None, **kwargs: Any
) -> LazySurroundGPOccMapper:
    """``mapper="gpocc"`` of ``GPOcc/Drive-v0`` (the entry point ``gpocc_env.street_mappers`` names).

    Args:
        checkpoint: A drive checkpoint (default: the shipped ``assets/checkpoints/gpocc_pp_drive.pt``).
        **kwargs: ``device`` and :class:`SurroundGPOccConfig` fields; the checkpoint's
            ``surround_mapper_defaults`` fill the others.
    """
    if checkpoint is None:
        from assets import asset_path

        checkpoint = asset_path("checkpoints", DRIVE_CHECKPOINT_NAME)
    return LazySurroundGPOccMapper(checkpoint, **kwargs)
