"""The foreign scenes: built from primitives, shipped as files that regenerate byte for byte."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from gpocc_env.agent import AgentConfig, navigation_grid
from gpocc_env.scenes import save_scene
from gpocc_env.scenes.foreign import FOREIGN_DIR, FOREIGN_SCENES, build_foreign_room, foreign_scene
from gpocc_env.voxels import voxelize_scene


def test_the_shipped_foreign_scenes_are_small_and_load():
    total = sum(p.stat().st_size for p in FOREIGN_DIR.iterdir())
    assert total < 1e6
    for i, name in enumerate(FOREIGN_SCENES):
        scene = foreign_scene(i)
        assert scene.name == name and scene.metadata["generator"] == "gpocc_env.scenes.foreign"
        assert {1, 2, 3}.issubset(scene.class_ids())  # ceiling, floor, wall
        assert len(scene.class_ids()) >= 7


@pytest.mark.parametrize("name", ["grey_bedroom", "octagon_lounge"])
def test_a_foreign_scene_regenerates_byte_identically(tmp_path, name):
    glb, sidecar = save_scene(build_foreign_room(name), tmp_path / name)
    for fresh in (glb, sidecar):
        shipped = FOREIGN_DIR / fresh.name
        assert (
            hashlib.sha256(fresh.read_bytes()).hexdigest() == hashlib.sha256(shipped.read_bytes()).hexdigest()
        ), f"{shipped} is out of date: run scripts/make_foreign_scenes.py"


def test_a_foreign_room_has_free_floor_and_its_furniture_voxelises_inside_the_walls():
    scene = build_foreign_room("hex_kitchen")
    nav = navigation_grid(scene, AgentConfig())
    xy = nav.sample_free_xy(np.random.default_rng(0), 0.3)
    assert scene.contains_xy(np.asarray(xy)[None])[0]
    occ = voxelize_scene(scene)
    assert (occ.labels == 8).sum() > 100  # the island (table)
    with pytest.raises(ValueError, match="valid rooms"):
        build_foreign_room("castle")
