"""Bundled scenes and resolve_scene."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from gpocc_env.scenes import (
    SPLITS,
    generate_scene,
    list_bundled_scenes,
    load_bundled_scene,
    resolve_scene,
    save_scene,
)
from gpocc_env.scenes.bundled import RECIPES, SCENES_DIR, build_bundled_scene


def test_bundled_scenes_are_listed_small_and_complete():
    names = list_bundled_scenes()
    assert names == sorted(r.name for r in RECIPES)
    total = sum(p.stat().st_size for p in SCENES_DIR.iterdir() if p.suffix in (".glb", ".json"))
    assert total < 5e6
    for recipe in RECIPES:
        scene = load_bundled_scene(recipe.name)
        assert scene.name == recipe.name and len(scene.metadata["rooms"]) == recipe.rooms
        assert scene.class_ids() == set(range(1, 12))
        assert not any(recipe.seed in r for r in SPLITS.values())  # not a train / val / test scene


def test_bundled_studio_regenerates_byte_identically(tmp_path):
    recipe = next(r for r in RECIPES if r.name == "studio")
    glb, sidecar = save_scene(build_bundled_scene(recipe), tmp_path / recipe.name)
    for fresh in (glb, sidecar):
        shipped = SCENES_DIR / fresh.name
        digest = hashlib.sha256(shipped.read_bytes()).hexdigest()
        assert hashlib.sha256(fresh.read_bytes()).hexdigest() == digest, (
            f"{shipped} is out of date: run scripts/make_bundled_scenes.py"
        )


def test_unknown_bundled_name_lists_choices():
    with pytest.raises(ValueError, match=r"no bundled scene 'castle'; bundled scenes are \['apartment'"):
        load_bundled_scene("castle")


def test_resolve_scene_accepts_every_spec(tmp_path):
    scene = generate_scene(3)
    assert resolve_scene(scene) is scene
    assert resolve_scene("studio").name == "studio"
    assert resolve_scene("train:3").name == scene.name
    assert resolve_scene("seed:3").metadata["seed"] == 3
    _, sidecar = save_scene(scene, tmp_path / "x")
    np.testing.assert_array_equal(resolve_scene(sidecar).parts[0].mesh.vertices, scene.parts[0].mesh.vertices)
    assert resolve_scene(tmp_path / "x.glb").name == scene.name
    with pytest.raises(
        ValueError, match=r"cannot make a scene of 'nowhere'.*'<split>:<index>' \(train:0\.\.99999"
    ):
        resolve_scene("nowhere")
    with pytest.raises(ValueError, match="cannot make a scene of 'dev:1'"):
        resolve_scene("dev:1")
