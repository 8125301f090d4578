"""Robust loading: wrong units and up axes refused with the fix, truncated files caught, missing
structure warned once, and the loader options reaching the env, its reset and the tour CLI."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
import trimesh

import gpocc_env  # noqa: F401  (registers the envs)
from gpocc_env.core.classes import ClassId
from gpocc_env.scenes import SceneLoadError
from gpocc_env.scenes.loaders import SceneLoadOptions, load_scene_file
from gpocc_env.scenes.loaders.checks import likely_unit
from gpocc_env.scenes.loaders.ply_reader import read_ply
from tests.gpocc_env.scenes import scan_fixtures as fx


@pytest.fixture(scope="module")
def room():
    return fx.scan_room()


def _labelled(path, room, vertices=None):
    return fx.write_scannet(
        path, "scene0001_00", room | ({"vertices": vertices} if vertices is not None else {})
    )


def test_implausible_sizes_are_refused_naming_the_likely_unit(tmp_path, room):
    ply = _labelled(tmp_path, room)
    with pytest.raises(
        SceneLoadError, match=r"400 m across and 250 m tall.*probably in metres: pass unit_scale=1"
    ) as err:
        load_scene_file(ply, unit_scale=100)  # the 730 m room
    assert err.value.reason == "implausible"
    cm = _labelled(tmp_path / "cm", room, room["vertices"] * 100)
    with pytest.raises(SceneLoadError, match=r"probably in centimetres: pass unit_scale=0\.01"):
        load_scene_file(cm)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert load_scene_file(cm, options={"unit_scale": 0.01}).bounds[1, 2] == pytest.approx(2.5, abs=1e-5)
    assert likely_unit(2.5 / 0.0254 * 1000, 1000)[0] == "inches"  # a file in inches read with unit_scale=1000
    with pytest.raises(SceneLoadError, match="probably in metres"):
        load_scene_file(ply, unit_scale=0.01)  # a 4 cm room


def test_an_upside_down_or_sideways_scan_suggests_the_other_axis(tmp_path, room):
    y_up = _labelled(tmp_path, room, room["vertices"][:, [0, 2, 1]] * [1, 1, -1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(SceneLoadError, match=r"floor stands vertical.*probably 'y'") as err:
            load_scene_file(y_up)
        assert err.value.reason == "implausible"
        scene = load_scene_file(y_up, options={"up_axis": "auto"})
    assert scene.metadata["up_axis"] == "y" and scene.floor_z == pytest.approx(0.0, abs=1e-6)
    flipped = _labelled(tmp_path / "flip", room, room["vertices"] * [1, -1, -1])  # z down: floor on top
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(SceneLoadError, match=r"floor lies at 100% of the scene's height"):
            load_scene_file(flipped)


def test_truncated_files_are_refused(tmp_path, room):
    ply = _labelled(tmp_path, room)
    data = ply.read_bytes()
    cut = tmp_path / "cut" / ply.name
    cut.parent.mkdir()
    cut.write_bytes(data[: len(data) * 2 // 3])
    with pytest.raises(SceneLoadError, match=r"the file is truncated \(\d+ faces announced") as err:
        load_scene_file(cut)
    assert err.value.reason == "unreadable"
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box(bounds=[[0, -0.1, -3], [4, 0, 0]]), node_name="Floor")
    scene.add_geometry(trimesh.creation.box(bounds=[[0, 0, -0.1], [4, 2.5, 0]]), node_name="Wall")
    obj = tmp_path / "room.obj"
    scene.export(obj)
    text = obj.read_text()
    (tmp_path / "half.obj").write_text(text[: text.index("\nf ") + 40])  # cut inside the face list
    with pytest.raises(
        SceneLoadError, match=r"half\.obj: the file is truncated|half\.obj: faces refer to vertex"
    ):
        load_scene_file(tmp_path / "half.obj")
    glb = tmp_path / "room.glb"
    scene.export(glb)
    (tmp_path / "cut.glb").write_bytes(glb.read_bytes()[:-100])
    with pytest.raises(SceneLoadError, match=r"cut\.glb: the file is truncated \(its header announces"):
        load_scene_file(tmp_path / "cut.glb")


def test_missing_structure_warns_once(tmp_path, room):
    keep = room["kind"] != list(fx.KINDS).index("ceiling")
    no_ceiling = room | {
        "quads": room["quads"][keep],
        "kind": room["kind"][keep],
        "instance": room["instance"][keep],
    }
    ply = fx.write_scannet(tmp_path, "scene0002_00", no_ceiling)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = load_scene_file(ply)
        load_scene_file(ply)
    structure = [w for w in caught if "has no ceiling geometry" in str(w.message)]
    assert len(structure) == 1 and int(ClassId.CEILING) not in scene.class_ids()


def test_ply_reader_quads_ascii_and_mixed_polygons(tmp_path, room):
    quads = fx.write_ply(
        tmp_path / "q.ply",
        room["vertices"],
        room["quads"],
        face_props={"object_id": room["instance"].astype("<i4")},
    )
    ascii_ = fx.write_ply(tmp_path / "a.ply", room["vertices"], room["quads"], face_props={"object_id": room["instance"].astype("<i4")}, binary=False)  # fmt: skip
    a, b = read_ply(quads), read_ply(ascii_)
    np.testing.assert_array_equal(a.triangles, fx.triangles(room["quads"]))
    np.testing.assert_array_equal(a.triangles, b.triangles)
    np.testing.assert_array_equal(a.face_values("object_id"), np.repeat(room["instance"], 2))
    np.testing.assert_array_equal(b.face_values("object_id"), np.repeat(room["instance"], 2))
    mixed = tmp_path / "m.ply"
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]], dtype=np.float64)
    header = "ply\nformat binary_little_endian 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
    header += "element face 2\nproperty list uchar int vertex_indices\nproperty int tag\nend_header\n"
    body = v.astype("<f4").tobytes() + bytes([4]) + np.array([0, 1, 2, 3, 7], "<i4").tobytes()
    body += bytes([3]) + np.array([1, 4, 2, 9], "<i4").tobytes()
    mixed.write_bytes(header.encode() + body)
    m = read_ply(mixed)
    np.testing.assert_array_equal(m.triangles, [[0, 1, 2], [0, 2, 3], [1, 4, 2]])
    np.testing.assert_array_equal(m.face_values("tag"), [7, 7, 9])


def test_loader_options_reach_the_env_reset_and_tour(tmp_path, room):
    y_up = _labelled(tmp_path, room, room["vertices"][:, [0, 2, 1]] * [1, 1, -1])
    plain = _labelled(tmp_path / "z", room)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make("GPOcc/Explore-v0", scene=str(y_up), scene_options={"up_axis": "y"}, mapper=None,
                       camera={"width": 16, "height": 16}, trace_backend="numpy")  # fmt: skip
        env.reset(seed=0)
        assert env.unwrapped.scene.metadata["up_axis"] == "y"
        env.reset(seed=0, options={"scene": str(plain), "scene_options": {"up_axis": "z"}})
        assert env.unwrapped.scene.metadata["up_axis"] == "z"
        with pytest.raises(SceneLoadError, match="floor stands vertical") as err:
            env.reset(options={"scene": str(y_up), "scene_options": {}})
        assert err.value.reason == "implausible"
        with pytest.raises(SceneLoadError, match="file not found") as err:
            env.reset(options={"scene": str(tmp_path / "gone.ply")})
        assert err.value.reason == "missing"
        env.close()
    from gpocc_env.cli.tour import main

    with pytest.raises(SystemExit):
        main(["--scene", str(y_up), "--scene-options", "[1]"])
    assert main(["--scene", str(y_up), "--scene-options", '{"up_axis": "y"}', "--poses", "1", "--size", "16",
                 "--out", str(tmp_path / "tour")]) == 0  # fmt: skip
    assert SceneLoadOptions.from_dict({"up_axis": "y"}).cache_key() != SceneLoadOptions().cache_key()
