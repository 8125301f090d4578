"""A tiny data set and a tiny model for the training tests."""

from __future__ import annotations

import pytest

from perception.data import DatasetConfig, build_dataset


@pytest.fixture(scope="session")
def tiny_train_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("train_ds")
    config = DatasetConfig(
        split="train", num_scenes=1, out_dir=str(root), frames_per_sequence=4, image_size=32, seed=1
    )
    build_dataset(config, progress=False)
    return root
