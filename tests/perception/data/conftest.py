"""A tiny data set (2 scenes x 4 frames at 32 x 32) shared by the data tests."""

from __future__ import annotations

import pytest

from perception.data import DatasetConfig, build_dataset


def tiny_config(out_dir, **changes) -> DatasetConfig:
    base = dict(
        split="train",
        num_scenes=2,
        out_dir=str(out_dir),
        frames_per_sequence=4,
        image_size=32,
        sequences_per_shard=1,
        seed=3,
    )
    base.update(changes)
    return DatasetConfig(**base)


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("tiny_ds")
    config = tiny_config(root)
    build_dataset(config, progress=False)
    return config
