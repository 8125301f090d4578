"""The builder: determinism across worker counts, resume, damaged / missing shards, config checks."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from perception.data import (
    DatasetConfig,
    DatasetError,
    FrameDataset,
    build_dataset,
    read_manifest,
    verify_shards,
)
from perception.data.shards import read_sequence, sha256_of, shard_name
from tests.perception.data.conftest import tiny_config


def _shas(root) -> list[str]:
    return [e["sha256"] for e in read_manifest(root)["shards"]]


@pytest.mark.slow  # spawns 2 workers (~1-2 min on a busy 2-core machine); rebuild determinism is in test_resume_*
def test_shards_do_not_depend_on_worker_count(tiny_dataset, tmp_path):
    config = tiny_config(tmp_path / "two_workers", workers=2)
    build_dataset(config, progress=False)
    assert _shas(config.out_path) == _shas(tiny_dataset.out_path)
    for e in read_manifest(config.out_path)["shards"]:
        assert sha256_of(config.out_path / e["file"]) == e["sha256"]


def test_other_seed_gives_other_walks(tiny_dataset, tmp_path):
    config = tiny_config(tmp_path / "seed", seed=4, num_scenes=1)
    build_dataset(config, progress=False)
    a = read_sequence(tiny_dataset.out_path / shard_name(0), 0, ("cam_to_world",))["cam_to_world"]
    b = read_sequence(config.out_path / shard_name(0), 0, ("cam_to_world",))["cam_to_world"]
    assert not np.allclose(a, b)


def test_resume_rebuilds_only_missing_and_damaged_shards(tiny_dataset, tmp_path):
    import shutil

    root = tmp_path / "resume"
    shutil.copytree(tiny_dataset.out_path, root)
    config = tiny_config(root)
    kept = root / shard_name(0)
    mtime = kept.stat().st_mtime_ns
    (root / shard_name(1)).unlink()
    build_dataset(config, resume=True, progress=False)
    assert kept.stat().st_mtime_ns == mtime  # valid shard kept, not rebuilt
    assert _shas(root) == _shas(tiny_dataset.out_path)  # the rebuilt shard is byte-identical
    verify_shards(root, read_manifest(root))


def test_resume_with_more_scenes_keeps_the_built_shards(tiny_dataset, tmp_path):
    """Growing num_scenes: the old shards are kept as they are, the new ones equal a fresh build's."""
    import shutil

    n = tiny_dataset.num_scenes
    root = tmp_path / "grow"
    shutil.copytree(tiny_dataset.out_path, root)
    mtime = (root / shard_name(0)).stat().st_mtime_ns
    build_dataset(tiny_config(root, num_scenes=n + 1), resume=True, progress=False)
    assert (root / shard_name(0)).stat().st_mtime_ns == mtime
    manifest = read_manifest(root)
    assert manifest["complete"] and manifest["num_sequences"] == n + 1
    fresh = tiny_config(tmp_path / "fresh", num_scenes=n + 1)
    build_dataset(fresh, progress=False)
    assert _shas(root) == _shas(fresh.out_path)
    verify_shards(root, manifest)


def test_resume_with_more_scenes_rebuilds_a_partial_last_shard(tmp_path):
    """2 sequences per shard: growing 3 -> 4 scenes keeps shard 0 and rebuilds shard 1 ([2] -> [2, 3])."""
    root = tmp_path / "partial"
    build_dataset(tiny_config(root, num_scenes=3, sequences_per_shard=2), progress=False)
    mtime = (root / shard_name(0)).stat().st_mtime_ns
    build_dataset(tiny_config(root, num_scenes=4, sequences_per_shard=2), resume=True, progress=False)
    manifest = read_manifest(root)
    assert (root / shard_name(0)).stat().st_mtime_ns == mtime
    assert [e["sequences"] for e in manifest["shards"]] == [[0, 1], [2, 3]]
    verify_shards(root, manifest)


def test_existing_data_set_needs_resume(tiny_dataset):
    with pytest.raises(DatasetError, match="resume"):
        build_dataset(tiny_config(tiny_dataset.out_path), progress=False)


def test_resume_with_another_config_is_an_error(tiny_dataset, tmp_path):
    import shutil

    root = tmp_path / "other"
    shutil.copytree(tiny_dataset.out_path, root)
    with pytest.raises(DatasetError, match="another config"):
        build_dataset(tiny_config(root, image_size=48), resume=True, progress=False)


def test_damaged_shard_is_named_with_the_fix(tiny_dataset, tmp_path):
    import shutil

    root = tmp_path / "damaged"
    shutil.copytree(tiny_dataset.out_path, root)
    path = root / shard_name(1)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match=r"shard_00001\.npz.*damaged.*--resume"):
        verify_shards(root, read_manifest(root))
    ds = FrameDataset(root)
    with pytest.raises(DatasetError, match=r"shard_00001\.npz is damaged.*--resume"):
        ds[len(ds) - 1]


def test_missing_shard_and_unfinished_manifest(tiny_dataset, tmp_path):
    import shutil

    root = tmp_path / "missing"
    shutil.copytree(tiny_dataset.out_path, root)
    os.remove(root / shard_name(0))
    with pytest.raises(DatasetError, match=r"shard_00000\.npz is missing.*--resume"):
        FrameDataset(root)[0]
    manifest = json.loads((root / "manifest.json").read_text())
    manifest["complete"] = False
    (root / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(DatasetError, match="did not finish"):
        FrameDataset(root)
    with pytest.raises(DatasetError, match=r"manifest\.json is missing"):
        FrameDataset(tmp_path)


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"split": "nope"}, "split"),
        ({"num_scenes": 0}, "num_scenes"),
        ({"image_size": -1}, "image_size"),
        ({"pitch_deg_range": (10.0, -10.0)}, "pitch_deg_range"),
        ({"first_scene": 9_999, "split": "val", "num_scenes": 2}, "exceed"),
    ],
)
def test_config_errors(changes, match, tmp_path):
    with pytest.raises(ValueError, match=match):
        tiny_config(tmp_path, **changes)


def test_config_from_dict_rejects_unknown_keys(tmp_path):
    with pytest.raises(ValueError, match="unknown keys"):
        DatasetConfig.from_dict({"split": "train", "num_scenes": 1, "out_dir": str(tmp_path), "bogus": 1})
    c = tiny_config(tmp_path)
    assert DatasetConfig.from_dict(c.to_dict()) == c


def test_the_data_sets_render_with_the_env_rig_class_at_their_own_far_plane():
    from gpocc_env.render.config import RENDER_ZFAR_M, CameraConfig

    config = DatasetConfig(split="val", num_scenes=1, out_dir="x", image_size=32, hfov_deg=70.0)
    camera = config.camera()
    # 20 m, not the env's 10 m: the shipped checkpoints were trained on data rendered to 20 m
    assert isinstance(camera, CameraConfig) and (camera.zfar, camera.width, camera.hfov_deg) == (
        RENDER_ZFAR_M,
        32,
        70.0,
    )
    assert camera.to_dict() == {
        **CameraConfig().to_dict(),
        "width": 32,
        "height": 32,
        "hfov_deg": 70.0,
        "zfar": 20.0,
    }
