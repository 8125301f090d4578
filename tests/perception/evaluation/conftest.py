"""A tiny data set (1 scene x 6 frames at 64 x 64: the oracle needs rays dense enough) and a tiny untrained checkpoint for the evaluation tests."""

from __future__ import annotations

import pytest
import torch

from perception.checkpoints import save_checkpoint
from perception.data import DatasetConfig, build_dataset
from perception.models import GPOccModel, preset
from tests.perception.tiny_model import TINY_MODEL


@pytest.fixture(scope="session")
def eval_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("eval_ds")
    config = DatasetConfig(
        split="val", num_scenes=1, out_dir=str(root), frames_per_sequence=6, image_size=64, seed=2
    )
    build_dataset(config, progress=False)
    return root


@pytest.fixture(scope="session")
def tiny_checkpoints(tmp_path_factory):
    root = tmp_path_factory.mktemp("eval_ckpt")
    out = {}
    for role in ("gpocc", "gpocc_pp"):
        torch.manual_seed(0)
        out[role] = str(save_checkpoint(root / f"{role}.pt", GPOccModel(preset(role, **TINY_MODEL))))
    # the same GPOcc++ weights shipped the way the built-in checkpoints are: unpruned, with a
    # calibrated embodied threshold
    torch.manual_seed(0)
    model = GPOccModel(preset("gpocc_pp", **TINY_MODEL, prune_tau=0.0))
    path = save_checkpoint(root / "calibrated.pt", model, mapper_defaults={"occupancy_threshold": 0.6})
    out["calibrated"] = str(path)
    # the same again with the shipped RGB-D model's kind of rule: anchors merged per ray
    rule = {"occupancy_threshold": 0.05, "anchors_per_ray": 1}
    out["merged"] = str(save_checkpoint(root / "merged.pt", model, mapper_defaults=rule))
    return out
