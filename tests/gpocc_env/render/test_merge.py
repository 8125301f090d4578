"""Merging parts into draw batches: one per material kind, one label batch per class."""

from __future__ import annotations

import numpy as np

from gpocc_env.core.classes import ClassId
from gpocc_env.render.demo_room import box_part, box_room_scene, textured_quad_part
from gpocc_env.render.gl_scene import baked_colors
from gpocc_env.render.merge import merge_scene
from gpocc_env.scenes.scene import SemanticScene

FLOOR = [np.array([[0, 0], [1, 0], [1, 1]])]


def test_room_merges_into_one_plain_and_one_textured_batch():
    scene = box_room_scene()
    merged = merge_scene(scene)
    assert len(merged.color_batches) == 2
    plain, textured = merged.color_batches
    assert plain.texture is None and textured.texture is not None and textured.texcoords is not None
    assert merged.num_triangles == sum(len(p.mesh.faces) for p in scene.parts)
    assert sorted(b.class_id for b in merged.label_batches) == sorted(scene.class_ids())


def test_identical_textures_share_a_batch_and_face_colours_survive():
    a = textured_quad_part((0.0, 0.0), (1.0, 1.0), 0.0, ClassId.FLOOR, 1)
    b = textured_quad_part((1.0, 0.0), (2.0, 1.0), 0.0, ClassId.FLOOR, 2)  # its own, equal image
    red = box_part((0, 0, 0), (1, 1, 1), ClassId.CHAIR, 3, "solid", (255, 0, 0))
    merged = merge_scene(SemanticScene([a, b, red], FLOOR))
    assert len(merged.color_batches) == 2
    plain = merged.color_batches[0]
    np.testing.assert_array_equal(np.unique(plain.colors, axis=0), [[255, 0, 0, 255]])
    assert len(plain.positions) == 3 * 12  # a box: 12 triangles, 3 unshared corners each


def test_label_batches_hold_both_windings():
    box = box_part((0, 0, 0), (1, 1, 1), ClassId.TABLE, 1, "solid")
    (batch,) = merge_scene(SemanticScene([box], FLOOR)).label_batches
    assert len(batch.faces) == 24
    np.testing.assert_array_equal(batch.faces[12:], batch.faces[:12, ::-1])


def test_baked_shading_is_ambient_plus_lambert():
    colors = np.full((3, 4), 200, dtype=np.uint8)
    normals = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    out = baked_colors(colors, normals, ambient=0.35)
    assert out[0, 0] == out[1, 0]  # two-sided
    assert out[0, 0] > out[2, 0] > 200 * 0.35  # the key light is mostly from above
    assert (out[:, 3] == 200).all()


def test_colour_batches_carry_each_corner_class_id():
    a = textured_quad_part((0.0, 0.0), (1.0, 1.0), 0.0, ClassId.FLOOR, 1)
    red = box_part((0, 0, 0), (1, 1, 1), ClassId.CHAIR, 2, "solid", (255, 0, 0))
    table = box_part((2, 0, 0), (3, 1, 1), ClassId.TABLE, 3, "solid")
    plain, textured = merge_scene(SemanticScene([red, a, table], FLOOR)).color_batches
    assert plain.class_ids.dtype == np.uint8 and len(plain.class_ids) == len(plain.positions)
    # Parts keep their order inside a batch: the chair's 36 corners first, then the table's.
    np.testing.assert_array_equal(plain.class_ids, [ClassId.CHAIR] * 36 + [ClassId.TABLE] * 36)
    np.testing.assert_array_equal(textured.class_ids, np.full(len(textured.positions), ClassId.FLOOR))
