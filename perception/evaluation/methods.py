"""The methods the evaluation compares: learned models, the oracle mapper, depth back-projection.

- :class:`ModelMethod`: a GPOcc / GPOcc++ checkpoint. Monocular: one frame, its Gaussians splatted on
  the local grid. Embodied: :class:`perception.mapping.GPOccMapper` (cache + Gaussian memory).
  ``prune_tau`` overrides the checkpoint's opacity pruning (0 = the "without opacity pruning" ablation);
  ``mapper_config`` sets the embodied mapper (e.g. free-space carving).
- :class:`OracleMethod`: :class:`gpocc_env.mappers.OracleMapper` on the rendered depth and labels
  (exact surfaces and classes: the upper bound of any mapper that sees only surfaces).
- :class:`DepthBackprojectionMethod`: the model's predicted surface points (the ray anchors at the
  predicted range, k = 0) voxelised with the class of their Gaussian; no Gaussians are splatted.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from gpocc_env.core.classes import NUM_CLASSES
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.mappers.oracle import OracleMapper
from gpocc_env.mappers.protocol import Frame, Mapper
from gpocc_env.voxels.trace.raycast import flat_voxel_index
from perception.checkpoints import load_checkpoint
from perception.evaluation.protocols import EvalFrame
from perception.mapping import GPOccMapper, GPOccMapperConfig
from perception.models import GPOccModel


def _frame_tensors(frame: Frame, device: torch.device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    img = torch.from_numpy(np.asarray(frame.rgb)).permute(2, 0, 1).float().div(255.0)[None, None]
    k = torch.tensor(frame.intrinsics.matrix, dtype=torch.float32)[None, None]
    pose = torch.tensor(np.asarray(frame.cam_to_world), dtype=torch.float32)[None, None]
    return img.to(device), k.to(device), pose.to(device)


def _sensor_depth(model: GPOccModel, frame: Frame, device: torch.device) -> torch.Tensor | None:
    """``[1, 1, H, W]`` z-depth (metres) for a model on the sensor-depth prior, else None."""
    if model.config.prior != "sensor_depth":
        return None
    return torch.from_numpy(np.asarray(frame.depth, dtype=np.float32))[None, None].to(device)


def with_prune_tau(model: GPOccModel, prune_tau: float | None) -> GPOccModel:
    """``model`` with another opacity-pruning threshold (same weights, eval mode, same device); None or
    its own threshold returns ``model`` itself."""
    return model if prune_tau is None else model.with_prune_tau(prune_tau)


def load_model(path: str | Path, prune_tau: float | None = None, device: str = "cpu") -> GPOccModel:
    """The checkpoint's model in eval mode, optionally with another opacity-pruning threshold."""
    return with_prune_tau(load_checkpoint(path, device=device).model, prune_tau)


class ModelMethod:
    """A learned model under both protocols (see the module docstring)."""

    def __init__(
        self,
        name: str,
        model: GPOccModel,
        device: str = "cpu",
        mapper_config: GPOccMapperConfig | None = None,
    ) -> None:
        self.name = name
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.mapper_config = mapper_config

    def predict_local(self, item: EvalFrame) -> np.ndarray:
        img, k, pose = _frame_tensors(item.frame, self.device)
        self.model.reset_stream()  # the monocular protocol: no history
        with torch.inference_mode():
            depth = _sensor_depth(self.model, item.frame, self.device)
            out = self.model(img, k, pose, depth, [[item.local_grid]])
        return out.occupancy[0, 0].argmax(-1).to(torch.uint8).cpu().numpy()

    def new_mapper(self) -> Mapper:
        return GPOccMapper(self.model, self.mapper_config, device=self.device)


class OracleMethod:
    """The oracle mapper (rendered depth + labels) under both protocols."""

    name = "Oracle mapper (upper bound)"

    def predict_local(self, item: EvalFrame) -> np.ndarray:
        mapper = OracleMapper()
        mapper.reset(item.local_grid)
        mapper.update([item.frame])
        return np.asarray(mapper.labels(item.local_grid)).copy()

    def new_mapper(self) -> Mapper:
        return OracleMapper()


class _BackprojectionMapper:
    """Surface points of each frame voxelised into the scene grid (the latest class wins)."""

    needs_labels = False

    def __init__(self, method: DepthBackprojectionMethod) -> None:
        self.method = method
        self._grid: VoxelGridSpec | None = None
        self._labels = np.zeros(0, dtype=np.uint8)

    def reset(self, scene_grid: VoxelGridSpec) -> None:
        self._grid = scene_grid
        self._labels = np.zeros(scene_grid.num_voxels, dtype=np.uint8)

    def update(self, frames: Sequence[Frame]) -> None:
        assert self._grid is not None, "reset(scene_grid) first"
        for f in frames:
            points, classes = self.method.surface_points(f)
            idx = flat_voxel_index(self._grid, points)
            ok = idx >= 0
            self._labels[idx[ok]] = classes[ok]

    def labels(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        assert self._grid is not None and (region is None or region == self._grid)
        return self._labels.reshape(self._grid.shape)

    def occupancy(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        return np.eye(NUM_CLASSES, dtype=np.float32)[self.labels(region)]

    def observed(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        return self.labels(region) > 0

    def close(self) -> None:
        self._grid = None


class DepthBackprojectionMethod:
    """Predicted surface points voxelised, no Gaussians (baseline; see the module docstring)."""

    name = "Depth back-projection"

    def __init__(self, model: GPOccModel, device: str = "cpu") -> None:
        self.device = torch.device(device)
        self.model = model.to(self.device)

    def surface_points(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """``([P, 3] world points, [P] uint8 classes)``: one per 1/4-resolution pixel."""
        img, k, pose = _frame_tensors(frame, self.device)
        self.model.reset_stream()
        was_training = self.model.training
        self.model.train()  # unpruned: Gaussians stay in anchor order (v, u, k)
        try:
            with torch.inference_mode():
                out = self.model(img, k, pose, _sensor_depth(self.model, frame, self.device))
        finally:
            self.model.train(was_training)
        kk = self.model.config.num_anchors
        g = out.gaussians_world[0][0]
        anchors = out.anchors_cam[0, 0].reshape(-1, kk, 3)[:, 0]  # [P, 3] camera, at the predicted range
        c2w = pose[0, 0]
        points = anchors @ c2w[:3, :3].T + c2w[:3, 3]
        classes = g.semantics.reshape(-1, kk, g.semantics.shape[-1])[:, 0].argmax(-1) + 1
        return points.double().cpu().numpy(), classes.to(torch.uint8).cpu().numpy()

    def predict_local(self, item: EvalFrame) -> np.ndarray:
        points, classes = self.surface_points(item.frame)
        out = np.zeros(item.local_grid.num_voxels, dtype=np.uint8)
        idx = flat_voxel_index(item.local_grid, points)
        ok = idx >= 0
        out[idx[ok]] = classes[ok]
        return out.reshape(item.local_grid.shape)

    def new_mapper(self) -> Mapper:
        return _BackprojectionMapper(self)
