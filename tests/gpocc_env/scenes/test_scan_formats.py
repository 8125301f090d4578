"""Each public scan layout, built tiny in its exact file layout: loads, renders, and its ground truth's
class volumes equal those of the labels the files were written with."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from gpocc_env.core.camera import pose_from_yaw_pitch
from gpocc_env.core.classes import IGNORE, ClassId
from gpocc_env.render import RenderConfig, SceneRenderer
from gpocc_env.scenes import SceneLoadError
from gpocc_env.scenes.loaders import ClassTable, detect_format, load_scene_file
from gpocc_env.voxels import voxelize_scene
from tests.gpocc_env.scenes import scan_fixtures as fx


@pytest.fixture(scope="module")
def room():
    return fx.scan_room()


@pytest.fixture(scope="module")
def reference_volumes(room):
    return voxelize_scene(fx.reference_scene(room), cache=False).class_volumes()


def _check(scene, reference_volumes, expected_format):
    assert scene.metadata["format"] == expected_format
    volumes = voxelize_scene(scene, cache=False).class_volumes()
    assert volumes == pytest.approx(reference_volumes, abs=1e-9)
    assert {k for k, v in volumes.items() if v > 0} == {
        "floor",
        "ceiling",
        "wall",
        "table",
        "chair",
        "furniture",
    }
    assert scene.floor_z == pytest.approx(0.0, abs=1e-6)
    pose = pose_from_yaw_pitch(np.array([2.0, 0.8, 1.2]), yaw=np.pi / 2, pitch=-0.3)
    with SceneRenderer(scene, RenderConfig(width=48, height=48)) as renderer:
        frame = renderer.render(pose, ("rgb", "depth", "labels"))
    seen = set(np.unique(frame.labels).tolist())
    assert {int(ClassId.FLOOR), int(ClassId.WALL)} <= seen and seen <= {1, 2, 3, 5, 8, 10}
    assert (frame.depth > 0).all()  # a closed room: every pixel hits something
    return frame


def test_replica(tmp_path, room, reference_volumes):
    root = fx.write_replica(tmp_path / "room_0", room)
    assert detect_format(root) == detect_format(root / "mesh.ply") == "replica"
    scene = load_scene_file(root)
    _check(scene, reference_volumes, "replica")
    assert load_scene_file(root / "habitat" / "mesh_semantic.ply").metadata["format"] == "replica"


def test_scannet_takes_photo_colours_not_the_label_palette(tmp_path, room, reference_volumes):
    labels = fx.write_scannet(tmp_path, "scene0000_00", room)
    scene = load_scene_file(labels)
    frame = _check(scene, reference_volumes, "scannet")
    colours = np.concatenate([np.asarray(p.mesh.visual.vertex_colors)[:, :3] for p in scene.parts])
    assert set(map(tuple, colours)) <= set(map(tuple, room["colors"]))  # photo colours only
    assert frame.rgb.std() > 0
    assert load_scene_file(tmp_path / "scene0000_00_vh_clean_2.ply").metadata["format"] == "scannet"


def test_matterport_by_mpcat40_and_an_extended_table(tmp_path, room, reference_volumes):
    ply = fx.write_matterport(tmp_path / "17DRP5sb8fy", "17DRP5sb8fy", room)
    assert detect_format(ply) == "mp3d"
    _check(load_scene_file(ply), reference_volumes, "mp3d")
    # the table is extendable: mpcat40 7 (cabinet) as a table instead of furniture
    scene = load_scene_file(ply, options={"class_map": {"mpcat40": {7: int(ClassId.TABLE)}}})
    assert voxelize_scene(scene, cache=False).class_volumes()["furniture"] == 0.0
    (tmp_path / "17DRP5sb8fy" / "category_mapping.tsv").unlink()
    with pytest.raises(SceneLoadError, match=r"category_mapping\.tsv") as err:
        load_scene_file(ply)
    assert err.value.reason == "unlabelled"


def test_hm3d(tmp_path, room, reference_volumes):
    glb = fx.write_hm3d(tmp_path / "00800-TEEsavR23oF", "TEEsavR23oF", room)
    assert detect_format(glb) == "hm3d"
    _check(load_scene_file(glb), reference_volumes, "hm3d")


def test_geometry_only_classifies_structure_and_warns(tmp_path, room):
    ply = fx.write_ply(tmp_path / "room.ply", room["vertices"], room["quads"])
    with pytest.warns(UserWarning, match=r"room\.ply: has no labels; classes from geometry"):
        scene = load_scene_file(ply)
    assert scene.metadata["format"] == "geometry"
    volumes = voxelize_scene(scene, cache=False).class_volumes()
    reference = voxelize_scene(fx.reference_scene(room), cache=False).class_volumes()
    for name in ("floor", "ceiling", "wall"):
        assert volumes[name] == pytest.approx(reference[name], rel=0.1)
    # the furniture becomes objects, except the tops of boxes (horizontal) that are not at floor height
    assert volumes["objects"] > 0 and volumes["table"] == volumes["chair"] == 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        y_up = fx.write_ply(tmp_path / "y.ply", room["vertices"][:, [0, 2, 1]] * [1, 1, -1], room["quads"])
        assert load_scene_file(y_up).metadata["up_axis"] == "y"  # the axis the floor and ceiling face


def test_class_table_vocabularies_and_extension():
    table = ClassTable()
    assert table.class_of_id("nyu40", 25) == ClassId.TVS and table.class_of_id("mpcat40", 22) == ClassId.TVS
    assert table.class_of_id("nyu40", 0) == IGNORE and table.class_of_id("mpcat40", 41) is None
    assert (
        table.class_of_name("Kitchen Cabinet") == ClassId.FURNITURE and table.class_of_name("void") == IGNORE
    )
    wider = table.extended({"names": {"kitchen island": int(ClassId.TABLE)}, "nyu40": {40: 10}})
    assert wider.class_of_name("kitchen island") == ClassId.TABLE and wider.class_of_id("nyu40", 40) == 10
    with pytest.raises(ValueError, match="unknown vocabularies"):
        table.extended({"ade20k": {1: 2}})


def test_a_room_shell_object_is_split_into_floor_walls_and_ceiling(tmp_path, room):
    import trimesh

    names = list(fx.KINDS)
    shell = np.isin(room["kind"], [names.index(k) for k in ("floor", "ceiling", "wall")])
    tri = fx.triangles(room["quads"][shell])
    z_up = trimesh.Trimesh(room["vertices"], tri, process=False)
    scene = trimesh.Scene()
    scene.add_geometry(z_up, node_name="RoomShell", geom_name="RoomShell")  # OBJ keeps geometry names
    scene.add_geometry(
        trimesh.creation.box(bounds=[[1, 1, 0], [1.4, 1.4, 0.9]]), node_name="Chair", geom_name="Chair"
    )
    path = tmp_path / "room.obj"
    scene.export(path)
    loaded = load_scene_file(path, up_axis="z")
    volumes = voxelize_scene(loaded, cache=False).class_volumes()
    keep = shell | (room["kind"] == names.index("chair"))
    subset = room | {
        "quads": room["quads"][keep],
        "kind": room["kind"][keep],
        "instance": room["instance"][keep],
    }
    reference = voxelize_scene(fx.reference_scene(subset), cache=False).class_volumes()
    assert volumes == pytest.approx(reference, abs=1e-9)
    assert volumes["objects"] == 0.0 and volumes["chair"] > 0 and volumes["wall"] > 0
