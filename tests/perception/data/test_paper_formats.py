"""The paper's layouts: export our sequences, read them back: identical ground truth, same evaluation numbers."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from gpocc_env.core.classes import IGNORE
from perception.data import SequenceDataset
from perception.data.paper import (
    detect_data_format,
    export_dataset,
    import_dataset,
    paper_sequence,
    resolve_data_dir,
)
from perception.data.paper.convert import write_sequences
from perception.data.paper.layout_io import intrinsics_from_file, intrinsics_to_file, swap_xy
from perception.data.sequence import SEQUENCE_KEYS, unpack_mask
from perception.data.shards import read_manifest, read_sequence
from perception.evaluation.methods import OracleMethod
from perception.evaluation.protocols import evaluate_embodied, evaluate_monocular


def _scores(summary):
    """A protocol summary without its timing, NaN (classes absent) made comparable."""
    if isinstance(summary, dict):
        return {k: _scores(v) for k, v in summary.items() if k != "fps"}
    return None if isinstance(summary, float) and np.isnan(summary) else summary


def _sequences(root):
    m = read_manifest(root)
    return [read_sequence(root / e["file"], s) for e in m["shards"] for s in e["sequences"]]


@pytest.fixture(scope="module")
def exported(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    export_dataset(tiny_dataset.out_dir, out, phase="val", progress=False)
    return out


def test_export_writes_the_exact_layouts(exported, tiny_dataset):
    assert sorted(p.name for p in exported.iterdir()) == [
        "gathered_data", "global_occ_package", "posed_images", "streme_occ_new_package", "val.txt", "val_online.txt",
    ]  # fmt: skip
    scenes = (exported / "val_online.txt").read_text().split()
    assert scenes == ["scene0000_00", "scene0001_00"]
    assert (exported / "val.txt").read_text().split()[:2] == ["scene0000_00/00000", "scene0000_00/00001"]
    with open(exported / "gathered_data" / "scene0000_00" / "00001.pkl", "rb") as f:
        frame = pickle.load(f)
    assert {"img", "depth_gt", "cam_pose", "intrinsic", "voxel_origin", "target_1_4"} <= set(frame)
    assert frame["target_1_4"].shape == (60, 60, 36) and frame["target_1_4"].dtype == np.uint8
    assert frame["img"] == "posed_images/scene0000_00/00001.jpg" and (exported / frame["img"]).is_file()
    assert (exported / "posed_images" / "scene0000_00" / "00001.png").is_file()  # 16-bit millimetre depth
    with open(exported / "global_occ_package" / "scene0000_00.pkl", "rb") as f:
        scene = pickle.load(f)
    assert set(scene) == {"scene_dim", "global_labels", "global_pts", "valid_img_paths", "global_mask"}
    x, y, z = scene["scene_dim"]
    assert scene["global_labels"].shape == (x, y, z) and scene["global_pts"].shape == (x, y, z, 3)
    # global_pts: voxel corners 0.08 m apart, the minimum being the grid's corner (the loader's origin)
    np.testing.assert_allclose(
        scene["global_pts"][1, 0, 0] - scene["global_pts"][0, 0, 0], [0.08, 0, 0], atol=1e-9
    )
    original = _sequences(__import__("pathlib").Path(tiny_dataset.out_dir))[0]
    np.testing.assert_allclose(
        scene["global_pts"].reshape(-1, 3).min(0), original["scene_grid_to_world"][:3, 3]
    )
    with open(exported / "streme_occ_new_package" / "val" / "scene0000_00_00003_new.pkl", "rb") as f:
        stream = pickle.load(f)
    assert stream["local_label"].shape == (60, 60, 36) and stream["mask_in_global"].shape == (x, y, z)


def test_conventions_axis_swap_pixel_centres_and_world_aligned_grids(tiny_dataset):
    labels = np.arange(60 * 60 * 36, dtype=np.int64).reshape(60, 60, 36) % 251
    assert swap_xy(labels)[3, 5, 7] == labels[5, 3, 7]  # stored [y, x, z]
    k = np.array([[20.0, 0, 16.0], [0, 20.0, 16.0], [0, 0, 1]])
    assert intrinsics_to_file(k)[0, 2] == 15.5 and np.array_equal(
        intrinsics_from_file(intrinsics_to_file(k)), k
    )
    original = _sequences(__import__("pathlib").Path(tiny_dataset.out_dir))[0]
    paper = paper_sequence(original)
    g = paper["local_grid_to_world"]
    assert np.allclose(g[:, :3, :3], np.eye(3))  # world-aligned, as Occ-ScanNet's voxel_origin grids
    steps = (g[:, :3, 3] - original["scene_grid_to_world"][:3, 3]) / 0.08
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)  # on the scene grid's lattice
    # the world-aligned grid covers the same place: its centre is our local grid's (x, y)
    half = np.array([2.4, 2.4, 1.44])
    ours = (
        np.einsum("tij,j->ti", original["local_grid_to_world"][:, :3, :3], half)
        + original["local_grid_to_world"][:, :3, 3]
    )
    assert np.abs((g[:, :3, 3] + half) - ours)[:, :2].max() <= 0.04 + 1e-9
    known = paper["local_labels"] != IGNORE
    ours_known = original["local_labels"] != IGNORE
    assert abs(known.mean() - ours_known.mean()) < 0.1 and (paper["local_labels"][known] > 0).any()


def test_round_trip_identical_ground_truth_and_evaluation(exported, tiny_dataset, tmp_path):
    originals = _sequences(__import__("pathlib").Path(tiny_dataset.out_dir))
    expected = [paper_sequence(a) for a in originals]
    assert detect_data_format(exported) == "embodiedocc"
    embodied = import_dataset(exported, tmp_path / "eo", "embodiedocc", "val", progress=False)
    mono = import_dataset(
        exported, tmp_path / "occ", "occscannet", "val", frames_per_sequence=4, progress=False
    )
    for got, want in zip(_sequences(embodied), expected, strict=True):
        for key in SEQUENCE_KEYS:
            np.testing.assert_array_equal(got[key], want[key], err_msg=key)
    for got, want in zip(_sequences(mono), expected, strict=True):
        for key in (
            "rgb",
            "depth",
            "labels",
            "intrinsics",
            "cam_to_world",
            "local_grid_to_world",
            "local_labels",
            "frustum_bits",
        ):
            np.testing.assert_array_equal(got[key], want[key], err_msg=key)
        # Occ-ScanNet has no scene grid: the fused one agrees with the scene ground truth where it knows
        g2w = got["scene_grid_to_world"]
        offset = np.round((g2w[:3, 3] - want["scene_grid_to_world"][:3, 3]) / 0.08).astype(int)
        fused = got["scene_labels"]
        idx = np.argwhere(fused != IGNORE)
        target = idx + offset
        inside = np.all((target >= 0) & (target < want["scene_labels"].shape), axis=1)
        assert inside.mean() > 0.9
        np.testing.assert_array_equal(
            fused[tuple(idx[inside].T)], want["scene_labels"][tuple(target[inside].T)]
        )
        assert unpack_mask(got["observed_bits"], tuple(got["scene_shape"])).any()
    reference = write_sequences(
        tmp_path / "ref", expected, {"split": "val", "frames_per_sequence": 4, "image_size": 32}
    )
    scores = {}
    for name, root in (("reference", reference), ("embodiedocc", embodied)):
        data = SequenceDataset(root)
        m = evaluate_monocular([OracleMethod()], data, 1, None, False)
        e = evaluate_embodied([OracleMethod()], data, None, False)
        scores[name] = (
            _scores({k: v.summary() for k, v in m.items()}),
            _scores({k: v.summary() for k, v in e.items()}),
        )
    assert scores["embodiedocc"] == scores["reference"]
    assert scores["reference"][1][OracleMethod.name]["iou"] > 0  # the numbers are not all zero
    assert resolve_data_dir(exported, "auto", "val", tmp_path / "eo") == str(tmp_path / "eo")  # reused


def test_evaluation_cli_reads_the_layout_and_gives_the_same_numbers(exported, tiny_dataset, tmp_path):
    import json
    from pathlib import Path

    from perception.evaluation.cli import main

    checkpoint = Path(__file__).resolve().parents[3] / "assets" / "checkpoints" / "gpocc_pp.pt"
    if not checkpoint.is_file():
        pytest.skip("the shipped checkpoint is not in this checkout")
    expected = [paper_sequence(a) for a in _sequences(Path(tiny_dataset.out_dir))]
    reference = write_sequences(
        tmp_path / "ref", expected, {"split": "val", "frames_per_sequence": 4, "image_size": 32}
    )
    results = {}
    for name, data, fmt in (("ref", reference, "gpocc"), ("eo", exported, "embodiedocc")):
        args = ["--data-dir", str(data), "--data-format", fmt, "--phase", "val", "--out-dir", str(tmp_path / f"out_{name}"),
                "--converted-data", str(tmp_path / "imported"), "--checkpoints", f"gpocc_pp={checkpoint}",
                "--no-progress", "--threads", "1"]  # fmt: skip
        assert main(args) == 0
        out = json.loads((tmp_path / f"out_{name}" / "results.json").read_text())
        results[name] = _scores({k: out[k] for k in ("monocular", "embodied")})
    assert results["eo"] == results["ref"]
    assert results["ref"]["embodied"]["GPOcc++"]["iou"] > 0


def test_occscannet_only_export_and_the_data_cli(tiny_dataset, tmp_path):
    from perception.data.paper.cli import main

    assert main(["export", "--data", tiny_dataset.out_dir, "--out", str(tmp_path / "occ"), "--format", "occscannet",
                 "--phase", "train", "--no-progress"]) == 0  # fmt: skip
    assert detect_data_format(tmp_path / "occ") == "occscannet"
    assert not (tmp_path / "occ" / "global_occ_package").exists()
    assert (
        main(["import", "--data", str(tmp_path / "occ"), "--out", str(tmp_path / "ours"), "--no-progress"])
        == 0
    )
    frames = SequenceDataset(tmp_path / "ours")
    assert len(frames) == 8  # 2 sequences x 4 frames, one frame per sequence by default
    assert (
        main(["import", "--data", str(tmp_path / "nothing"), "--out", str(tmp_path / "x")]) == 2
    )  # one-line error


def test_training_cli_trains_on_the_layout(exported, tmp_path):
    from perception.training.cli import main

    status = main(
        ["--data-dir", str(exported), "--data-format", "embodiedocc", "--phase", "val",
         "--converted-data", str(tmp_path / "imported"), "--out-dir", str(tmp_path / "run"),
         "--preset", "gpocc_no_ray_sampling",
         "--model", '{"feature_dim": 16, "backbone_widths": [8, 8, 16, 16], "head_hidden": 16}',
         "--monocular-steps", "2", "--warmup-steps", "1", "--num-threads", "1", "--no-progress"]
    )  # fmt: skip
    assert status == 0 and (tmp_path / "run" / "model.pt").is_file()
    assert read_manifest(tmp_path / "imported")["config"]["source_format"] == "embodiedocc"
