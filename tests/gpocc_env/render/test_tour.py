"""The scene tour CLI (lives here until tests/gpocc_env/cli exists): files written, map, poses."""

from __future__ import annotations

import numpy as np

from gpocc_env.cli.tour import format_volume_table, main, top_down_map, tour_poses
from gpocc_env.core.classes import ClassId
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.render.demo_room import box_room_scene
from gpocc_env.voxels import SceneOccupancy, voxelize_scene


def test_top_down_map_takes_highest_non_ceiling_voxel_north_up():
    labels = np.zeros((3, 2, 4), dtype=np.uint8)
    labels[0, 0, :] = [ClassId.FLOOR, ClassId.TABLE, ClassId.OBJECTS, ClassId.CEILING]
    labels[2, 1, 0] = ClassId.FLOOR
    occ = SceneOccupancy(VoxelGridSpec(np.zeros(3), 0.08, (3, 2, 4)), labels)
    top = top_down_map(occ)
    assert top.shape == (2, 3)
    assert top[1, 0] == ClassId.OBJECTS  # x = 0, y = 0 is the bottom-left pixel
    assert top[0, 2] == ClassId.FLOOR and top[0, 0] == 0


def test_tour_poses_are_free_and_inside_the_room():
    scene = box_room_scene()
    occ = voxelize_scene(scene, disk_cache=False)
    poses = tour_poses(scene, occ, 3)
    assert len(poses) == 3
    xy = np.array([p[:2, 3] for p in poses])
    assert scene.contains_xy(xy).all()
    idx, inside = occ.grid.world_to_index(np.array([p[:3, 3] for p in poses]))
    assert inside.all() and (occ.labels[tuple(idx.T)] == 0).all()
    assert np.linalg.norm(xy[0] - xy[1]) > 1.0  # spread out


def test_main_writes_images_and_prints_volumes(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("GPOCC_CACHE", str(tmp_path / "cache"))
    assert main(["--scene", "seed:3", "--poses", "2", "--size", "64", "--out", str(tmp_path / "tour")]) == 0
    names = sorted(p.name for p in (tmp_path / "tour").iterdir())
    assert names == sorted(
        [
            "depth_0.png",
            "depth_1.png",
            "labels_0.png",
            "labels_1.png",
            "rgb_0.png",
            "rgb_1.png",
            "topdown_gt.png",
        ]
    )
    out = capsys.readouterr().out
    assert "wall" in out and "total" in out


def test_volume_table_sorts_and_totals():
    table = format_volume_table({"wall": 2.0, "bed": 3.0, "sofa": 0.0})
    lines = table.splitlines()
    assert lines[2].startswith("bed") and lines[3].startswith("wall") and "sofa" not in table
    assert lines[-1].split()[-1] == "5.000"
