"""Domain randomisation of a scene: deterministic, leaves its input alone, keeps labels consistent."""

from __future__ import annotations

import numpy as np
import pytest

from gpocc_env.core.classes import ClassId
from gpocc_env.scenes import generate_scene
from gpocc_env.scenes.randomize import SceneRandomization, randomize_scene


@pytest.fixture(scope="module")
def scene():
    return generate_scene(123)


def _colors(s):
    return [
        np.asarray(p.mesh.visual.vertex_colors).tobytes() if p.mesh.visual.kind == "vertex" else b"tex"
        for p in s.parts
    ]


def test_same_stream_same_scene_and_the_input_is_unchanged(scene):
    before = [np.asarray(p.mesh.vertices).copy() for p in scene.parts]
    a = randomize_scene(scene, np.random.default_rng(5), SceneRandomization())
    b = randomize_scene(scene, np.random.default_rng(5), SceneRandomization())
    assert [p.name for p in a.parts] == [p.name for p in b.parts]
    assert all(
        np.array_equal(p.mesh.vertices, q.mesh.vertices) for p, q in zip(a.parts, b.parts, strict=True)
    )
    assert _colors(a) == _colors(b)
    assert all(np.array_equal(v, p.mesh.vertices) for v, p in zip(before, scene.parts, strict=True))
    c = randomize_scene(scene, np.random.default_rng(6), SceneRandomization())
    assert _colors(c) != _colors(a)
    assert a.metadata["randomized"] and "randomized" not in scene.metadata


def test_grey_only_makes_every_part_plain_grey(scene):
    cfg = SceneRandomization(
        keep_appearance=0, grey=1, random_color=0, random_texture=0, clutter=(0, 0), pillars=(0, 0)
    )
    out = randomize_scene(scene, np.random.default_rng(0), cfg)
    for p in out.parts:
        rgb = np.asarray(p.mesh.visual.vertex_colors)[:, :3]
        assert (rgb == rgb[:, :1]).all() and len(np.unique(rgb)) == 1
    assert [p.class_id for p in out.parts] == [p.class_id for p in scene.parts]


def test_clutter_and_pillars_are_added_on_the_floor_with_their_classes(scene):
    cfg = SceneRandomization(clutter=(4, 4), pillars=(1, 1), scale_probability=0.0)
    out = randomize_scene(scene, np.random.default_rng(1), cfg)
    added = out.parts[len(scene.parts) :]
    assert len(added) == 5
    assert sorted(p.class_id for p in added) == [int(ClassId.WALL)] + [int(ClassId.OBJECTS)] * 4
    for p in added:
        lo = p.mesh.bounds[0]
        assert abs(lo[2] - scene.floor_z) < 1e-6
        assert scene.contains_xy(p.mesh.centroid[None, :2])[0]
    assert len({p.instance_id for p in added}) == 5 and min(p.instance_id for p in added) > max(
        q.instance_id for q in scene.parts
    )


def test_rescaled_furniture_keeps_its_base_on_the_floor_and_the_shell_is_untouched(scene):
    cfg = SceneRandomization(
        scale_probability=1.0, scale_xy=(1.2, 1.2), scale_z=(1.25, 1.25), clutter=(0, 0), pillars=(0, 0)
    )
    out = randomize_scene(scene, np.random.default_rng(2), cfg)
    changed = 0
    for p, q in zip(scene.parts, out.parts, strict=True):
        if p.kind == "shell":
            assert np.array_equal(p.mesh.vertices, q.mesh.vertices)
        elif not np.array_equal(p.mesh.vertices, q.mesh.vertices):
            changed += 1
            assert q.mesh.bounds[1, 2] - scene.floor_z == pytest.approx(
                1.25 * (p.mesh.bounds[1, 2] - scene.floor_z), rel=1e-6, abs=0.2
            )
    assert changed > 0


@pytest.mark.parametrize(
    "bad",
    [
        {"grey": 1.5},
        {"scale_xy": (1.2, 1.0)},
        {"clutter": (-1, 2)},
        {"grey_level": (0, 300)},
        {"texture_size": 1},
    ],
)
def test_config_checks(bad):
    with pytest.raises(ValueError):
        SceneRandomization(**bad)
    with pytest.raises(ValueError, match="unknown keys"):
        SceneRandomization.from_dict({"colour": 1})
