"""Calibrating the embodied decision rule on the train split (threshold x carving x merge radius).

The embodied memory splats the Gaussians of all the frames of a sequence together, so a voxel's
``occ = 1 - prod_i (1 - g_i)`` (paper sec:gs2occ) collects the hedges of every frame that saw it; the
argmax, right for one frame, then over-reports occupancy (on the shipped GPOcc++, train sequences
0-7: precision 27 % at recall 75 %). :func:`calibrate_embodied` streams each sequence through the
model once, replays the model's outputs into one :class:`~perception.mapping.GPOccMapper` per
carving margin and memory merge radius (the paper's ``epsilon``, sec:online), splats each memory
once and scores every threshold on it. It is the embodied
protocol (:func:`~perception.evaluation.protocols.evaluate_embodied`) with the decision rule varied:
each setting scores what that protocol scores with the mapper so configured (the tests check it).
Opacity pruning belongs to the model: pass one loaded with another ``prune_tau``
(:func:`~perception.evaluation.methods.load_model`) to calibrate it too.

Pick the setting on the train split and only then score it on val: the val split stays unseen.
``benchmarks/embodied_calibration.py`` is the command line.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from gpocc_env.metrics.occupancy import OccupancyMetrics
from perception.data.datasets import SequenceDataset
from perception.evaluation.protocols import sequence_frames
from perception.mapping import GPOccMapper, GPOccMapperConfig
from perception.memory import MemoryConfig
from perception.models.gpocc import GPOccModel
from perception.splatting.fields import check_occupancy_threshold, labels_from_probabilities


@dataclass(frozen=True)
class CalibrationSetting:
    """One decision rule: the occupancy threshold (None = argmax), the carving margin (None = off),
    the memory's merge radius ``epsilon`` (None = :class:`~perception.memory.MemoryConfig`'s
    default, the paper's 0.02 m) and the mapper's per-ray budget (None = all K anchors, the paper)."""

    occupancy_threshold: float | None
    carving_margin: float | None
    merge_radius: float | None = None
    anchors_per_ray: int | None = None

    def mapper_config(self) -> GPOccMapperConfig:
        carving = {} if self.carving_margin is None else {"carving_margin": self.carving_margin}
        memory = MemoryConfig() if self.merge_radius is None else MemoryConfig(merge_radius=self.merge_radius)
        return GPOccMapperConfig(
            memory=memory,
            free_space_carving=self.carving_margin is not None,
            occupancy_threshold=self.occupancy_threshold,
            anchors_per_ray=self.anchors_per_ray,
            **carving,
        )

    def label(self) -> str:
        tau = "argmax" if self.occupancy_threshold is None else f"tau={self.occupancy_threshold}"
        carve = "no carving" if self.carving_margin is None else f"carving {self.carving_margin} m"
        radius = "" if self.merge_radius is None else f", merge radius {self.merge_radius} m"
        budget = "" if self.anchors_per_ray is None else f", {self.anchors_per_ray} anchors per ray"
        return f"{tau}, {carve}{radius}{budget}"


@dataclass
class CalibrationResult:
    """Summed confusion matrices per setting over the sequences scored."""

    sequences: list[int] = field(default_factory=list)
    metrics: dict[CalibrationSetting, OccupancyMetrics] = field(default_factory=dict)

    def merge(self, other: CalibrationResult) -> None:
        """Add another run's sequences (e.g. a parallel process) to this one."""
        overlap = set(self.sequences) & set(other.sequences)
        if overlap:
            raise ValueError(f"CalibrationResult.merge: sequences {sorted(overlap)} were scored twice")
        self.sequences += other.sequences
        for s, m in other.metrics.items():
            self.metrics.setdefault(s, OccupancyMetrics()).merge(m)

    def rows(self) -> list[dict[str, Any]]:
        """One row per setting: label, IoU, mIoU, precision and recall (percent)."""
        out = []
        for s, m in self.metrics.items():
            tp, fp, fn = m.binary_counts()
            out.append(
                {
                    "setting": s.label(),
                    "occupancy_threshold": s.occupancy_threshold,
                    "carving_margin": s.carving_margin,
                    "merge_radius": s.merge_radius,
                    "anchors_per_ray": s.anchors_per_ray,
                    "iou": 100.0 * m.iou(),
                    "miou": 100.0 * m.miou(),
                    "precision": 100.0 * tp / max(tp + fp, 1),
                    "recall": 100.0 * tp / max(tp + fn, 1),
                }
            )
        return out

    def best(self) -> dict[str, Any]:
        """The row with the highest IoU (mIoU breaks ties)."""
        return max(self.rows(), key=lambda r: (round(r["iou"], 6), r["miou"]))

    def to_dict(self) -> dict[str, Any]:
        return {
            "sequences": list(self.sequences),
            "settings": [
                {
                    "occupancy_threshold": s.occupancy_threshold,
                    "carving_margin": s.carving_margin,
                    "merge_radius": s.merge_radius,
                    "anchors_per_ray": s.anchors_per_ray,
                    "confusion": m.confusion.tolist(),
                }
                for s, m in self.metrics.items()
            ],
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CalibrationResult:
        out = cls(sequences=[int(s) for s in d["sequences"]])
        for row in d["settings"]:
            m = OccupancyMetrics()
            m.confusion = np.asarray(row["confusion"], dtype=np.int64)
            # .get: files written before the merge radius and the per-ray budget were axes hold
            # their defaults
            setting = CalibrationSetting(
                row["occupancy_threshold"],
                row["carving_margin"],
                row.get("merge_radius"),
                row.get("anchors_per_ray"),
            )
            out.metrics[setting] = m
        return out


class _StreamProxy:
    """Stands in for the model inside a mapper: records its ``stream_step`` outputs, or replays them.

    The first mapper of a sequence runs the model through a recording proxy; the others replay the
    recorded outputs in order, so the model runs once per sequence whatever the number of settings.
    """

    def __init__(self, model: GPOccModel, replay: Sequence[Any] | None = None) -> None:
        self.model = model
        self.config = model.config
        self.recorded: list[Any] = []
        self._replay: Iterator[Any] | None = None if replay is None else iter(replay)

    def to(self, device: torch.device) -> _StreamProxy:
        self.model.to(device)
        return self

    def eval(self) -> _StreamProxy:
        self.model.eval()
        return self

    def reset_stream(self) -> None:
        if self._replay is None:
            self.model.reset_stream()

    def stream_step(self, *args: Any, **kwargs: Any) -> Any:
        if self._replay is not None:
            return next(self._replay)
        out = self.model.stream_step(*args, **kwargs)
        self.recorded.append(out)
        return out


def calibrate_embodied(
    model: GPOccModel,
    data: SequenceDataset,
    sequences: Sequence[int],
    thresholds: Sequence[float | None],
    carving_margins: Sequence[float | None],
    merge_radii: Sequence[float | None] = (None,),
    progress: bool = True,
    anchors_per_ray: Sequence[int | None] = (None,),
) -> CalibrationResult:
    """Score every (threshold, carving margin, merge radius, per-ray budget) under the embodied protocol.

    Args:
        model: The model, in eval mode (it runs once per sequence).
        data: The calibration split (the train split; never the one reported).
        sequences: Indices into ``data``.
        thresholds: Occupancy thresholds in (0, 1); None is the argmax.
        carving_margins: Free-space carving margins (metres); None is carving off.
        merge_radii: Memory merge radii ``epsilon`` (metres); None is the memory's default.
        progress: A tqdm bar over the sequences.
        anchors_per_ray: The mapper's per-ray budgets; None keeps all K anchors.
    """
    for t in thresholds:
        check_occupancy_threshold(t, "calibrate_embodied thresholds")
    for c in carving_margins:
        if c is not None and not c >= 0:
            raise ValueError(f"calibrate_embodied: carving margins must be None or >= 0 m, got {c!r}")
    for r in merge_radii:
        if r is not None and not r > 0:
            raise ValueError(f"calibrate_embodied: merge radii must be None or > 0 m, got {r!r}")
    # one mapper (one memory) per (carving, radius, budget); the thresholds only change the decision
    settings = {
        (c, r, n): [CalibrationSetting(t, c, r, n) for t in thresholds]
        for c in carving_margins
        for r in merge_radii
        for n in anchors_per_ray
    }
    result = CalibrationResult(sequences=[int(s) for s in sequences])
    result.metrics = {s: OccupancyMetrics() for row in settings.values() for s in row}
    model.eval()
    for s in tqdm(result.sequences, desc="calibration", unit="seq", disable=not progress):
        item = data[s]
        frames = [f.frame for f in sequence_frames(item)]
        grid, gt, scored = item["scene_grid"], item["scene_labels"], item["observed"].any(axis=0)
        recorded: list[Any] | None = None
        for row in settings.values():
            proxy = _StreamProxy(model, recorded)
            mapper = GPOccMapper(proxy, row[0].mapper_config())  # type: ignore[arg-type]
            mapper.reset(grid)
            for f in frames:
                mapper.update([f])
            recorded = proxy.recorded if recorded is None else recorded
            probs = torch.from_numpy(mapper.occupancy(grid))
            for setting in row:
                labels = labels_from_probabilities(probs, setting.occupancy_threshold)
                result.metrics[setting].update(labels.to(torch.uint8).numpy(), gt, scored)
            mapper.close()
    return result
