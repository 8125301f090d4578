"""save_scene / load_scene: exact round trip and clear errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from gpocc_env.scenes import SceneLoadError, ScenePart, SemanticScene, generate_scene, load_scene, save_scene


def _image(mesh):
    material = mesh.visual.material  # SimpleMaterial when generated, PBRMaterial when loaded from glTF
    return getattr(material, "image", None) or material.baseColorTexture


def _assert_same(a: SemanticScene, b: SemanticScene) -> None:
    assert a.name == b.name and a.floor_z == b.floor_z and a.metadata == b.metadata
    assert len(a.floor_polygons) == len(b.floor_polygons)
    for pa, pb in zip(a.floor_polygons, b.floor_polygons, strict=True):
        np.testing.assert_array_equal(pa, pb)
    assert len(a.parts) == len(b.parts)
    for x, y in zip(a.parts, b.parts, strict=True):
        assert (x.class_id, x.instance_id, x.kind, x.name) == (y.class_id, y.instance_id, y.kind, y.name)
        np.testing.assert_array_equal(x.mesh.vertices, y.mesh.vertices)
        np.testing.assert_array_equal(x.mesh.faces, y.mesh.faces)
        assert x.mesh.visual.kind == y.mesh.visual.kind
        if x.mesh.visual.kind == "vertex":
            np.testing.assert_array_equal(x.mesh.visual.vertex_colors, y.mesh.visual.vertex_colors)
        else:
            np.testing.assert_allclose(x.mesh.visual.uv, y.mesh.visual.uv, atol=1e-6)


def test_round_trip_preserves_generated_scene(tmp_path):
    for seed in (0, 5):  # seed 5 has textured floors and walls
        scene = generate_scene(seed)
        glb, sidecar = save_scene(scene, tmp_path / f"s{seed}.glb")
        assert glb.suffix == ".glb" and sidecar == tmp_path / f"s{seed}.json"
        _assert_same(scene, load_scene(sidecar))
        loaded = load_scene(tmp_path / f"s{seed}")
        _assert_same(scene, loaded)
        # Parts that shared a texture image still share one image object (the renderer batches by it).
        shared = [
            len({id(_image(p.mesh)) for p in s.parts if p.mesh.visual.kind == "texture"})
            for s in (scene, loaded)
        ]
        assert shared[0] == shared[1]


def test_glb_is_y_up_for_other_viewers(tmp_path):
    part = ScenePart(trimesh.creation.box(bounds=[[0, 0, 0], [1, 2, 3]]), 10, 1, "solid", "cabinet")
    scene = SemanticScene([part], [np.array([[0, 0], [1, 0], [1, 2], [0, 2]])])
    glb, _ = save_scene(scene, tmp_path / "box")
    raw = trimesh.load(str(glb), force="scene", process=False)
    np.testing.assert_allclose(raw.bounds, [[0, 0, -2], [1, 3, 0]])  # z-up height 3 became y
    back = load_scene(glb)
    np.testing.assert_allclose(back.parts[0].mesh.bounds, [[0, 0, 0], [1, 2, 3]])


def test_missing_sidecar_is_a_clear_error(tmp_path):
    glb, sidecar = save_scene(generate_scene(2), tmp_path / "a")
    sidecar.unlink()
    with pytest.raises(SceneLoadError, match=r"a\.json: scene sidecar not found.*load_scene_file"):
        load_scene(glb)


def test_version_mismatch_is_a_clear_error(tmp_path):
    _, sidecar = save_scene(generate_scene(2), tmp_path / "a")
    data = json.loads(sidecar.read_text())
    data["version"] = 99
    sidecar.write_text(json.dumps(data))
    with pytest.raises(SceneLoadError, match="version 99 is not supported"):
        load_scene(sidecar)


def test_part_count_mismatch_is_a_clear_error(tmp_path):
    _, sidecar = save_scene(generate_scene(2), tmp_path / "a")
    data = json.loads(sidecar.read_text())
    data["parts"].pop()
    sidecar.write_text(json.dumps(data))
    with pytest.raises(SceneLoadError, match=r"mesh nodes but its sidecar a\.json lists"):
        load_scene(sidecar)


def test_corrupt_glb_and_foreign_json_are_clear_errors(tmp_path):
    glb, sidecar = save_scene(generate_scene(2), tmp_path / "a")
    glb.write_bytes(b"not a glb")
    with pytest.raises(SceneLoadError, match="cannot read the GLB"):
        load_scene(glb)
    sidecar.write_text(json.dumps({"hello": 1}))
    with pytest.raises(SceneLoadError, match="not a gpocc-semantic-scene sidecar"):
        load_scene(sidecar)
