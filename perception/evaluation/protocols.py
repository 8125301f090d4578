"""The two evaluation protocols (docs/architecture.md §3 "Metrics"; paper "Datasets and Metrics").

- Monocular (Occ-ScanNet): every scored frame alone, its local 60 x 60 x 36 grid, the voxels whose
  centre projects into the image with z > 0 (the stored frustum mask).
- Embodied (EmbodiedOcc-ScanNet): a sequence's frames streamed in order into a mapper (for the
  learned models: the model's key/value cache + the Gaussian memory), one splat at the end on the
  scene grid, scored on the union of the frames' observed masks.

TP / FP / FN are summed over the split (:class:`gpocc_env.metrics.occupancy.OccupancyMetrics`).
A *method* is anything with ``predict_local(frame) -> [60, 60, 36] uint8`` for the monocular
protocol and ``new_mapper() -> Mapper`` for the embodied one (:mod:`perception.evaluation.methods`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from tqdm import tqdm

from gpocc_env.core.camera import CameraIntrinsics
from gpocc_env.core.grid import LOCAL_GRID_SHAPE, VOXEL_SIZE
from gpocc_env.mappers.protocol import Frame, Mapper, occupancy_labels
from gpocc_env.metrics.occupancy import OccupancyMetrics
from perception.data.datasets import SequenceDataset
from perception.data.sequence import grid_from_transform


@dataclass
class EvalFrame:
    """One posed frame of a sequence with its local ground truth (numpy, as the data set stores it).

    Attributes:
        frame: The env's :class:`Frame` (rgb, depth, intrinsics, pose, rendered labels).
        local_grid: The frame's local grid (:class:`VoxelGridSpec`).
        local_labels: ``[60, 60, 36]`` uint8 ground truth.
        frustum: ``[60, 60, 36]`` bool scored voxels.
    """

    frame: Frame
    local_grid: Any
    local_labels: np.ndarray
    frustum: np.ndarray


class Method(Protocol):
    name: str

    def predict_local(self, item: EvalFrame) -> np.ndarray: ...  # -> [60, 60, 36] uint8 class ids

    def new_mapper(self) -> Mapper: ...


@dataclass
class ProtocolResult:
    """Metrics of one method under one protocol, and its speed.

    Attributes:
        metrics: The summed confusion matrix.
        seconds: Wall time of the method's own work (prediction / mapper updates), summed.
        frames: Frames it processed.
    """

    metrics: OccupancyMetrics = field(default_factory=OccupancyMetrics)
    seconds: float = 0.0
    frames: int = 0

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else float("nan")

    def summary(self) -> dict[str, Any]:
        out = self.metrics.summary()
        out.update(fps=self.fps, frames=self.frames)
        return out


def sequence_frames(item: dict[str, Any]) -> list[EvalFrame]:
    """The frames of a :class:`SequenceDataset` item as :class:`EvalFrame` s."""
    out = []
    rgb = (item["images"].permute(0, 2, 3, 1).numpy() * 255.0 + 0.5).astype(np.uint8)
    for t in range(rgb.shape[0]):
        k = item["intrinsics"][t].double().numpy()
        h, w = rgb.shape[1:3]
        frame = Frame(
            rgb=rgb[t],
            depth=item["depth"][t].numpy(),
            intrinsics=CameraIntrinsics.from_matrix(k, w, h),
            cam_to_world=item["cam_to_world"][t].double().numpy(),
            labels=item["labels"][t],
            timestep=t,
        )
        grid = grid_from_transform(
            item["local_grid_to_world"][t].double().numpy(), LOCAL_GRID_SHAPE, VOXEL_SIZE
        )
        out.append(EvalFrame(frame, grid, item["local_labels"][t].numpy(), item["frustum"][t].numpy()))
    return out


def evaluate_monocular(
    methods: list[Method],
    data: SequenceDataset,
    frame_stride: int = 1,
    max_sequences: int | None = None,
    progress: bool = True,
) -> dict[str, ProtocolResult]:
    """Monocular protocol for every method on the same frames (every ``frame_stride``-th of each sequence)."""
    results = {m.name: ProtocolResult() for m in methods}
    n = len(data) if max_sequences is None else min(max_sequences, len(data))
    for s in tqdm(range(n), desc="monocular", unit="seq", disable=not progress):
        for item in sequence_frames(data[s])[::frame_stride]:
            for m in methods:
                t0 = time.perf_counter()
                pred = m.predict_local(item)
                r = results[m.name]
                r.seconds += time.perf_counter() - t0
                r.frames += 1
                r.metrics.update(pred, item.local_labels, item.frustum)
    return results


def evaluate_embodied(
    methods: list[Method],
    data: SequenceDataset,
    max_sequences: int | None = None,
    progress: bool = True,
) -> dict[str, ProtocolResult]:
    """Embodied protocol: stream each sequence into each method's mapper, score the union of observed masks.

    ``seconds`` counts the mapper updates (the per-frame streaming cost); the final splat is not a
    per-frame cost and is left out of the FPS.
    """
    results = {m.name: ProtocolResult() for m in methods}
    n = len(data) if max_sequences is None else min(max_sequences, len(data))
    for s in tqdm(range(n), desc="embodied", unit="seq", disable=not progress):
        item = data[s]
        frames = sequence_frames(item)
        grid = item["scene_grid"]
        scored = item["observed"].any(axis=0)
        for m in methods:
            mapper = m.new_mapper()
            mapper.reset(grid)
            r = results[m.name]
            for f in frames:
                t0 = time.perf_counter()
                mapper.update([f.frame])
                r.seconds += time.perf_counter() - t0
                r.frames += 1
            pred = occupancy_labels(mapper, grid)
            r.metrics.update(np.asarray(pred), item["scene_labels"], scored)
            mapper.close()
    return results
