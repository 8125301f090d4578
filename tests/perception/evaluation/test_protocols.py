"""Both protocols on a tiny set: exact counts for known predictions, the oracle near the top, models run."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from gpocc_env.core.classes import NUM_CLASSES
from gpocc_env.mappers.protocol import occupancy_labels
from perception.data import SequenceDataset
from perception.evaluation import (
    DepthBackprojectionMethod,
    ModelMethod,
    OracleMethod,
    evaluate_embodied,
    evaluate_monocular,
    load_model,
    sequence_frames,
)
from perception.models import GPOccModel, preset
from perception.priors.sensor_depth import downsample_depth_to_range
from tests.perception.tiny_model import TINY_MODEL


class _TruthMapper:
    """Knows the scene labels; the embodied protocol must then score exactly IoU 1."""

    def __init__(self, labels):
        self.labels_ = labels

    def reset(self, grid):
        self.grid = grid

    def update(self, frames):
        pass

    def labels(self, region=None):
        return self.labels_

    def occupancy(self, region=None):
        return np.eye(NUM_CLASSES, dtype=np.float32)[self.labels_]

    def observed(self, region=None):
        return np.ones(self.labels_.shape, dtype=bool)

    def close(self):
        pass


class _Truth:
    name = "truth"

    def __init__(self, scene_labels):
        self.scene_labels = np.where(scene_labels == 255, 0, scene_labels).astype(np.uint8)

    def predict_local(self, item):
        return np.where(item.local_labels == 255, 0, item.local_labels).astype(np.uint8)

    def new_mapper(self):
        return _TruthMapper(self.scene_labels)


class _Empty(_Truth):
    name = "empty"

    def predict_local(self, item):
        return np.zeros_like(item.local_labels)

    def new_mapper(self):
        return _TruthMapper(np.zeros_like(self.scene_labels))


def test_known_predictions_give_exact_scores(eval_data):
    data = SequenceDataset(eval_data)
    methods = [_Truth(data[0]["scene_labels"]), _Empty(data[0]["scene_labels"])]
    for res in (
        evaluate_monocular(methods, data, progress=False),
        evaluate_embodied(methods, data, progress=False),
    ):
        truth, empty = res["truth"].summary(), res["empty"].summary()
        assert truth["iou"] == pytest.approx(100.0) and truth["fp"] == 0 and truth["fn"] == 0
        seen = [v for v in truth["per_class"].values() if not math.isnan(v)]
        assert seen and all(v == pytest.approx(100.0) for v in seen)
        assert empty["iou"] == 0.0 and empty["tp"] == 0 and empty["fn"] == truth["tp"]
    mono = evaluate_monocular(methods, data, progress=False)["truth"]
    frames = sequence_frames(data[0])
    assert mono.frames == len(frames)
    scored = sum(int((f.frustum & (f.local_labels != 255)).sum()) for f in frames)
    assert mono.metrics.summary()["num_voxels"] == scored  # TP/FP/FN summed over every frustum voxel


def test_oracle_is_near_perfect_on_observed_voxels(eval_data):
    data = SequenceDataset(eval_data)
    emb = evaluate_embodied([OracleMethod()], data, progress=False)[OracleMethod.name].summary()
    mono = evaluate_monocular([OracleMethod()], data, frame_stride=2, progress=False)[
        OracleMethod.name
    ].summary()
    # exact depth and classes: almost no false positive; misses only where the 64 x 64 rays are sparse
    assert emb["tp"] / (emb["tp"] + emb["fp"]) > 0.97
    assert emb["iou"] > 65.0 and emb["miou"] > 50.0
    # monocular scores the whole frustum, occluded voxels included: the oracle sees only surfaces
    assert 20.0 < mono["iou"] < emb["iou"]


def test_models_and_baseline_run_under_both_protocols(eval_data, tiny_checkpoints):
    data = SequenceDataset(eval_data)
    model = load_model(tiny_checkpoints["gpocc_pp"])
    methods = [ModelMethod("m", model), DepthBackprojectionMethod(load_model(tiny_checkpoints["gpocc_pp"]))]
    mono = evaluate_monocular(methods, data, frame_stride=3, progress=False)
    emb = evaluate_embodied(methods, data, progress=False)
    for res in (mono, emb):
        for r in res.values():
            s = r.summary()
            assert s["num_voxels"] > 0 and 0.0 <= s["iou"] <= 100.0 and s["fps"] > 0
    assert mono["m"].frames == 2 and emb["m"].frames == 6
    # depth back-projection marks one voxel class per surface point: never more voxels than points
    item = sequence_frames(data[0])[0]
    pred = methods[1].predict_local(item)
    assert 0 < int((pred > 0).sum()) <= (64 // 4) ** 2
    mapper = methods[1].new_mapper()
    mapper.reset(data[0]["scene_grid"])
    mapper.update([item.frame])
    assert occupancy_labels(mapper, data[0]["scene_grid"]).shape == data[0]["scene_grid"].shape


def test_no_pruning_model_keeps_every_gaussian(tiny_checkpoints):
    pruned = load_model(tiny_checkpoints["gpocc"])
    unpruned = load_model(tiny_checkpoints["gpocc"], prune_tau=0.0)
    assert unpruned.config.prune_tau == 0.0 and pruned.config.prune_tau > 0
    for a, b in zip(pruned.state_dict().values(), unpruned.state_dict().values(), strict=True):
        assert (a == b).all()


def test_a_sensor_depth_model_gets_the_frame_depth_under_both_protocols(eval_data):
    """The RGB-D prior needs the rendered depth; the methods must pass it (and it must matter)."""
    torch.manual_seed(0)
    model = GPOccModel(preset("gpocc_pp", prior="sensor_depth", **TINY_MODEL)).eval()
    data = SequenceDataset(eval_data)
    method, backproj = ModelMethod("rgbd", model), DepthBackprojectionMethod(model)
    mono = evaluate_monocular([method, backproj], data, frame_stride=3, progress=False)
    emb = evaluate_embodied([method], data, progress=False)
    assert mono["rgbd"].frames == 2 and emb["rgbd"].frames == 6
    item = sequence_frames(data[0])[0]
    far = dataclasses.replace(item, frame=dataclasses.replace(item.frame, depth=item.frame.depth * 1.5))
    assert (method.predict_local(item) != method.predict_local(far)).any()
    # the back-projected surface points lie at the measured range (4 x 4 block medians)
    points, _ = backproj.surface_points(item.frame)
    cam = np.asarray(item.frame.cam_to_world)
    distance = np.linalg.norm(points - cam[:3, 3], axis=1)
    k = torch.tensor(item.frame.intrinsics.matrix, dtype=torch.float32)[None]
    target, valid = downsample_depth_to_range(torch.from_numpy(item.frame.depth).float()[None], k)
    np.testing.assert_allclose(distance[valid.flatten().numpy()], target[valid].numpy(), rtol=1e-4, atol=1e-4)
