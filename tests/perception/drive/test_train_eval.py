"""Training on a tiny drive data set (resumable) and the nuScenes-layout evaluation of its checkpoint."""

from __future__ import annotations

import json

import pytest
import torch

from gpocc_env.mappers.surround import SurroundOracleMapper
from perception.data.drive import DriveDatasetConfig, build_drive_dataset
from perception.drive.config import DriveTrainConfig
from perception.drive.dataset import DriveClipDataset
from perception.drive.evaluate import NUSCENES_COLUMNS, evaluate_mapper, nuscenes_table
from perception.drive.mapper import SurroundGPOccMapper
from perception.drive.train import DriveTrainer, enet_class_weights
from tests.perception.drive.conftest import TINY, TINY_SIZE


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory) -> str:
    root = tmp_path_factory.mktemp("drive_data") / "val"
    build_drive_dataset(DriveDatasetConfig("val", 1, str(root), frames=3, width=64, height=32))
    return str(root)


def test_clips_have_the_surround_layout(tiny_data):
    ds = DriveClipDataset(tiny_data, clip_length=2, image_size=(32, 16))
    item = ds[0]
    assert (
        len(ds) == 2 and item["images"].shape == (2, 6, 3, 16, 32) and item["depth"].shape == (2, 6, 16, 32)
    )
    assert item["ego_labels"].shape == (100, 100, 16)
    full = DriveClipDataset(tiny_data, clip_length=2)[0]
    torch.testing.assert_close(item["intrinsics"][..., 0, 0], full["intrinsics"][..., 0, 0] / 2)
    assert len(enet_class_weights(ds)) == 17


def test_training_resumes_and_its_checkpoint_maps(tiny_data, tmp_path):
    cfg = dict(
        data_dir=tiny_data, out_dir=str(tmp_path / "run"), model=TINY, image_size=TINY_SIZE, total_steps=3
    )
    first = DriveTrainer(DriveTrainConfig(**cfg, max_steps_this_run=2))
    path = first.run()
    assert (
        first.step == 2
        and json.loads((tmp_path / "run" / "log.jsonl").read_text().splitlines()[-1])["step"] == 2
    )
    second = DriveTrainer(DriveTrainConfig(**cfg))
    assert second.step == 2  # resumed from train_state.pt
    for a, b in zip(first.model.state_dict().values(), second.model.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    second.run()
    assert second.step == 3
    result = evaluate_mapper(
        lambda: SurroundGPOccMapper.from_checkpoint(path, image_size=TINY_SIZE), tiny_data
    )
    assert result.steps == 3 and 0.0 <= result.iou <= 100.0 and len(result.per_class) == 16
    oracle = evaluate_mapper(SurroundOracleMapper, tiny_data)
    assert oracle.iou > 0 and oracle.miou > 0
    table = nuscenes_table({"tiny": result, "oracle": oracle})
    assert table.splitlines()[0].split(" | ")[1:3] == ["IoU", "mIoU"] and NUSCENES_COLUMNS[-1] in table
