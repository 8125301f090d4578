"""File loaders: GLB / OBJ by node names, labelled PLY, axes and units, unknown names, errors."""

from __future__ import annotations

import struct
import warnings

import numpy as np
import pytest
import trimesh

from gpocc_env.core.classes import IGNORE, ClassId
from gpocc_env.scenes import SceneLoadError, generate_scene, save_scene
from gpocc_env.scenes.loaders import NYU40_TO_CLASS, NameRules, load_scene_file
from gpocc_env.scenes.loaders.name_rules import name_words


def _named_scene() -> trimesh.Scene:
    """A y-up scene: a 4 x 3 m floor slab, a wall, a chair, a table of top + leg, and a mystery node."""
    scene = trimesh.Scene()
    scene.add_geometry(
        trimesh.creation.box(bounds=[[0, -0.1, -3], [4, 0, 0]]), node_name="Floor", geom_name="g0"
    )
    scene.add_geometry(
        trimesh.creation.box(bounds=[[0, 0, -0.1], [4, 2.5, 0]]), node_name="Wall_North", geom_name="g1"
    )
    scene.add_geometry(
        trimesh.creation.box(bounds=[[1, 0, -1], [1.5, 0.9, -0.5]]),
        node_name="OfficeChair.001",
        geom_name="g2",
    )
    scene.graph.update(
        frame_to="DiningTable",
        frame_from="world",
        matrix=trimesh.transformations.translation_matrix([2.0, 0.0, -2.0]),
    )
    scene.add_geometry(
        trimesh.creation.box(bounds=[[0, 0.7, 0], [1, 0.75, 0.6]]),
        node_name="top",
        geom_name="g3",
        parent_node_name="DiningTable",
    )
    scene.add_geometry(
        trimesh.creation.box(bounds=[[0, 0, 0], [0.05, 0.7, 0.05]]),
        node_name="leg",
        geom_name="g4",
        parent_node_name="DiningTable",
    )
    scene.add_geometry(
        trimesh.creation.box(bounds=[[3, 0, -1], [3.2, 0.2, -0.8]]), node_name="Thingamajig", geom_name="g5"
    )
    return scene


def _by_name(scene):
    return {p.name: p for p in scene.parts}


@pytest.mark.parametrize("suffix", [".glb", ".obj"])
def test_named_nodes_map_to_classes(tmp_path, suffix):
    path = tmp_path / f"room{suffix}"
    if suffix == ".glb":
        _named_scene().export(path)
    else:  # OBJ cannot hold a hierarchy: bake it and keep one object per node
        flat = _named_scene()
        with path.open("w") as f:
            offset = 1
            for node in flat.graph.nodes_geometry:
                transform, geom = flat.graph[node]
                mesh = flat.geometry[geom].copy()
                mesh.apply_transform(transform)
                label = {"top": "DiningTable_top", "leg": "DiningTable_leg"}.get(node, node)
                f.write(f"o {label}\n")
                f.writelines(f"v {x} {y} {z}\n" for x, y, z in mesh.vertices)
                f.writelines(f"f {a + offset} {b + offset} {c + offset}\n" for a, b, c in mesh.faces)
                offset += len(mesh.vertices)
    with pytest.warns(UserWarning, match=r"1 node names matched no class rule and became objects \(11\)"):
        scene = load_scene_file(path)
    parts = _by_name(scene)
    top, leg = ("top", "leg") if suffix == ".glb" else ("DiningTable_top", "DiningTable_leg")
    assert parts["Floor"].class_id == ClassId.FLOOR and parts["Floor"].kind == "shell"
    assert parts["Wall_North"].class_id == ClassId.WALL
    assert parts["OfficeChair.001"].class_id == ClassId.CHAIR and parts["OfficeChair.001"].kind == "solid"
    assert parts[top].class_id == parts[leg].class_id == ClassId.TABLE
    assert parts["Thingamajig"].class_id == ClassId.OBJECTS
    if suffix == ".glb":  # the table's parts share the parent's instance and its transform is baked
        assert parts[top].instance_id == parts[leg].instance_id
        np.testing.assert_allclose(parts[leg].mesh.bounds, [[2, 1.95, 0], [2.05, 2, 0.7]], atol=1e-6)
    # y-up -> z-up: the wall rises along z, the floor top is at z = 0 and spans y 0..3
    np.testing.assert_allclose(parts["Wall_North"].mesh.bounds[:, 2], [0, 2.5], atol=1e-6)
    assert scene.floor_z == pytest.approx(0.0, abs=1e-6)
    assert scene.contains_xy(np.array([[2.0, 1.5]]))[0] and not scene.contains_xy(np.array([[5.0, 1.5]]))[0]


def test_unknown_ignore_policy_and_unit_scale(tmp_path):
    path = tmp_path / "room.glb"
    _named_scene().export(path)
    with pytest.warns(UserWarning, match=r"became unknown \(255, ignored\): \['Thingamajig'\]"):
        scene = load_scene_file(path, rules=NameRules(unknown="ignore"), unit_scale=0.5)
    parts = _by_name(scene)
    assert parts["Thingamajig"].class_id == IGNORE
    np.testing.assert_allclose(parts["Wall_North"].mesh.bounds[:, 2], [0, 1.25], atol=1e-6)


def test_a_wrong_up_axis_is_refused_naming_the_other_and_auto_finds_it(tmp_path):
    path = tmp_path / "room.glb"
    _named_scene().export(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(
            SceneLoadError, match=r"floor stands vertical.*probably 'y'; pass up_axis='y'"
        ) as err:
            load_scene_file(path, up_axis="z")
        assert err.value.reason == "implausible"
        scene = load_scene_file(path, options={"up_axis": "auto"})
    np.testing.assert_allclose(_by_name(scene)["Floor"].mesh.bounds[:, 2], [-0.1, 0], atol=1e-6)
    np.testing.assert_allclose(_by_name(scene)["Wall_North"].mesh.bounds[:, 2], [0, 2.5], atol=1e-6)


def test_name_rules_word_matching_and_order():
    rules = NameRules()
    assert name_words("TVStand_01") == " tvstand 01 " and name_words("officeChair") == " office chair "
    assert rules.match("TVStand_01") == ClassId.FURNITURE
    assert rules.match("tv.003") == ClassId.TVS
    assert rules.match("Nightstand") == ClassId.FURNITURE and rules.match("Bed_Double") == ClassId.BED
    assert rules.match("floor_lamp") == ClassId.OBJECTS and rules.match("FloorTiles") == ClassId.FLOOR
    assert rules.match("drugstore") is None  # 'rug' must be a whole word
    assert rules.match("Tabletop") == ClassId.TABLE and rules.match("door_frame_2") == ClassId.WALL
    custom = rules.with_rules({"gizmo": int(ClassId.TVS)})
    assert custom.match("Gizmo_1") == ClassId.TVS
    with pytest.raises(ValueError, match=r"classes are 1\.\.11"):
        NameRules(rules=(("chair", 12),))
    with pytest.raises(ValueError, match="unknown must be"):
        NameRules(unknown="drop")


def _write_ply(path, vertices, faces, labels=None, binary=True, field="label"):
    props = [
        "property float x",
        "property float y",
        "property float z",
        "property uchar red",
        "property uchar green",
        "property uchar blue",
        "property uchar alpha",
    ]
    if labels is not None:
        props.append(f"property ushort {field}")
    header = (
        "\n".join(
            [
                "ply",
                f"format {'binary_little_endian' if binary else 'ascii'} 1.0",
                f"element vertex {len(vertices)}",
                *props,
                f"element face {len(faces)}",
                "property list uchar int vertex_indices",
                "end_header",
            ]
        )
        + "\n"
    )
    if binary:
        body = b""
        for i, v in enumerate(vertices):
            body += struct.pack("<fffBBBB", *v, 120, 130, 140, 255)
            if labels is not None:
                body += struct.pack("<H", labels[i])
        for f in faces:
            body += struct.pack("<Biii", 3, *f)
        path.write_bytes(header.encode() + body)
    else:
        lines = [
            " ".join(map(str, [*v, 120, 130, 140, 255] + ([labels[i]] if labels is not None else [])))
            for i, v in enumerate(vertices)
        ]
        lines += [f"3 {a} {b} {c}" for a, b, c in faces]
        path.write_text(header + "\n".join(lines) + "\n")


def _scan_like():
    """A z-up 2 x 2 m floor (NYU40 2), a chair quad (5) above it, a quad labelled 0 and one labelled 99."""
    v = [[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0],
         [0.5, 0.5, 0.45], [1, 0.5, 0.45], [1, 1, 0.45], [0.5, 1, 0.45],
         [0, 0, 1], [0, 1, 1], [0, 1, 2], [0, 0, 2],
         [1, 0, 1], [1, 1, 1], [1, 1, 2], [1, 0, 2]]  # fmt: skip
    f = [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7], [8, 9, 10], [8, 10, 11], [12, 13, 14], [12, 14, 15]]
    labels = [2, 2, 2, 2, 5, 5, 5, 5, 0, 0, 0, 0, 99, 99, 99, 99]
    return np.array(v, dtype=np.float64), np.array(f), labels


@pytest.mark.parametrize("binary", [True, False])
def test_labeled_ply_maps_nyu40(tmp_path, binary):
    path = tmp_path / "scene0000_00_vh_clean_2.labels.ply"
    v, f, labels = _scan_like()
    _write_ply(path, v, f, labels, binary=binary)
    with pytest.warns(UserWarning, match=r"labels \[99\] are not in the class table and became objects"):
        scene = load_scene_file(path)
    classes = {p.class_id: p for p in scene.parts}
    assert set(classes) == {ClassId.FLOOR, ClassId.CHAIR, ClassId.OBJECTS, IGNORE}
    assert len(classes[ClassId.FLOOR].mesh.faces) == 2 and len(classes[ClassId.CHAIR].mesh.faces) == 2
    assert classes[ClassId.CHAIR].kind == "shell"  # an open scanned surface is not filled
    assert scene.name == "scene0000_00_vh_clean_2"
    assert scene.floor_z == pytest.approx(0.0)
    np.testing.assert_allclose(scene.floor_polygons[0].min(0), [0, 0]) and np.testing.assert_allclose(
        scene.floor_polygons[0].max(0), [2, 2]
    )


def test_ply_majority_vote_up_axis_and_custom_map(tmp_path):
    path = tmp_path / "scan.ply"
    v = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 1]], dtype=np.float64)  # y-up: the triangle is horizontal
    _write_ply(path, v, np.array([[0, 1, 2]]), [7, 3, 3])
    scene = load_scene_file(path, up_axis="y", unit_scale=2.0, label_map={3: int(ClassId.SOFA)})
    assert [p.class_id for p in scene.parts] == [ClassId.SOFA]  # two of three vertices say 3
    np.testing.assert_allclose(scene.parts[0].mesh.bounds, [[0, -2, 0], [2, 0, 0]], atol=1e-6)
    assert NYU40_TO_CLASS[25] == ClassId.TVS and NYU40_TO_CLASS[8] == ClassId.WALL


def test_ply_without_labels_is_a_clear_error(tmp_path):
    path = tmp_path / "scan.ply"
    v, f, _ = _scan_like()
    _write_ply(path, v, f, labels=None)
    with pytest.raises(
        SceneLoadError, match=r"scan\.ply: has no labels: no per-vertex or per-face property 'label'"
    ) as err:
        load_scene_file(path, options={"unlabelled": "error"})
    assert err.value.reason == "unlabelled"
    _write_ply(path, v, f, labels=[1] * len(v), field="nyu40")
    assert load_scene_file(path, label_field="nyu40").parts[0].class_id == ClassId.WALL


def test_files_without_geometry_or_unreadable_are_clear_errors(tmp_path):
    empty = tmp_path / "points.ply"
    empty.write_text(
        "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
        "property float z\nend_header\n0 0 0\n1 1 1\n"
    )
    with pytest.raises(SceneLoadError, match=r"points\.ply: has no faces"):
        load_scene_file(empty)
    bad = tmp_path / "broken.glb"
    bad.write_bytes(b"glTF\x02\x00\x00\x00garbage")
    with pytest.raises(SceneLoadError, match=r"broken\.glb: the file is truncated") as err:
        load_scene_file(bad)
    assert err.value.reason == "unreadable"
    with pytest.raises(SceneLoadError, match=r"missing\.obj: file not found") as err:
        load_scene_file(tmp_path / "missing.obj")
    assert err.value.reason == "missing"
    (tmp_path / "x.stl").write_text("solid x\nendsolid x\n")
    with pytest.raises(SceneLoadError, match=r"unsupported scene file type '\.stl'") as err:
        load_scene_file(tmp_path / "x.stl")
    assert err.value.reason == "unsupported"
    lines = tmp_path / "lines.obj"
    lines.write_text("o Chair\nv 0 0 0\nv 1 0 0\nl 1 2\n")
    with pytest.raises(SceneLoadError, match=r"lines\.obj: contains no triangle geometry"):
        load_scene_file(lines)


def test_mesh_without_any_known_name_is_a_no_labels_error(tmp_path):
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box(), node_name="node_0", geom_name="geometry_0")
    path = tmp_path / "anon.glb"
    scene.export(path)
    with pytest.raises(
        SceneLoadError, match=r"anon\.glb: has no labels: none of its 1 node names matched"
    ) as err:
        load_scene_file(path, options={"unlabelled": "error"})
    assert err.value.reason == "unlabelled"


def test_own_glb_with_sidecar_goes_through_load_scene(tmp_path):
    original = generate_scene(2)
    glb, _ = save_scene(original, tmp_path / "studio")
    loaded = load_scene_file(glb)
    assert [p.class_id for p in loaded.parts] == [p.class_id for p in original.parts]
    np.testing.assert_array_equal(loaded.parts[5].mesh.vertices, original.parts[5].mesh.vertices)
