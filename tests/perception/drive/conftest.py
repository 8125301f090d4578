"""A tiny random outdoor GPOcc++ and its checkpoint, shared by the drive tests."""

from __future__ import annotations

import pytest
import torch

from perception.checkpoints import save_checkpoint
from perception.drive.config import drive_model_config
from perception.drive.mapper import DEFAULTS_KEY
from perception.models import GPOccModel

TINY = {
    "feature_dim": 16,
    "backbone_widths": (8, 8, 16, 16),
    "head_hidden": 16,
    "fusion_heads": 2,
    "fusion_blocks": 1,
    "num_anchors": 2,
}
TINY_SIZE = (64, 32)  # (width, height) the tiny model sees


def tiny_model(name: str = "gpocc_pp", seed: int = 0) -> GPOccModel:
    torch.manual_seed(seed)
    return GPOccModel(drive_model_config(name, **TINY)).eval()


@pytest.fixture(scope="session")
def tiny_drive_checkpoint(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("drive_ckpt") / "tiny_drive.pt"
    extra = {DEFAULTS_KEY: {"image_size": list(TINY_SIZE)}}
    save_checkpoint(path, tiny_model(), extra=extra)
    return str(path)
