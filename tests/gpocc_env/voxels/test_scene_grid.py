"""Scene voxelization: class priority, shells vs solids, caching."""

from __future__ import annotations

import numpy as np
import pytest

from gpocc_env.core.classes import ClassId
from gpocc_env.render.demo_room import box_part, box_room_scene
from gpocc_env.scenes.scene import SemanticScene
from gpocc_env.voxels import PRIORITY_ASCENDING, priority_rank, voxelize_scene
from gpocc_env.voxels import cache as vcache
from gpocc_env.voxels.priority import resolve_claims

FLOOR = [np.array([[0, 0], [1, 0], [1, 1]])]


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(vcache.CACHE_ENV_VAR, str(tmp_path))
    vcache.memory_clear()
    yield
    vcache.memory_clear()


def test_priority_rule_smaller_specific_things_win():
    order = [ClassId.OBJECTS, ClassId.TVS, ClassId.CHAIR, ClassId.TABLE, ClassId.SOFA, ClassId.BED]
    order += [ClassId.FURNITURE, ClassId.WINDOW, ClassId.WALL, ClassId.FLOOR, ClassId.CEILING, 255]
    ranks = [priority_rank(c) for c in order]
    assert ranks == sorted(ranks, reverse=True) and len(set(ranks)) == len(ranks)
    assert priority_rank(0) == 0 and len(PRIORITY_ASCENDING) == 12


def test_resolve_claims_keeps_highest_priority_regardless_of_order():
    a = (int(ClassId.FURNITURE), np.array([0, 1, 2]))
    b = (int(ClassId.OBJECTS), np.array([2, 3]))
    for claims in ([a, b], [b, a]):
        np.testing.assert_array_equal(resolve_claims(5, claims), [10, 10, 11, 11, 0])


def test_overlapping_parts_take_the_priority_class():
    cabinet = box_part((0.0, 0.0, 0.0), (0.8, 0.8, 0.8), ClassId.FURNITURE, 1, "solid")
    vase = box_part((0.2, 0.2, 0.4), (0.4, 0.4, 1.2), ClassId.OBJECTS, 2, "solid")  # sunk into the cabinet
    occ = voxelize_scene(SemanticScene([vase, cabinet], FLOOR), disk_cache=False)
    centres = occ.grid.centers()
    in_vase = np.all((centres > [0.2, 0.2, 0.4]) & (centres < [0.4, 0.4, 1.2]), axis=-1)
    in_cab_only = np.all((centres > [0.0, 0.0, 0.0]) & (centres < [0.8, 0.8, 0.8]), axis=-1) & ~np.all(
        (centres > [0.1, 0.1, 0.3]) & (centres < [0.5, 0.5, 1.3]), axis=-1
    )
    assert (occ.labels[in_vase] == ClassId.OBJECTS).all()
    assert (occ.labels[in_cab_only] == ClassId.FURNITURE).all()


def test_shell_is_a_surface_and_solid_is_filled():
    shell = box_part((0.0, 0.0, 0.0), (1.6, 1.6, 1.6), ClassId.WALL, 1, "shell")
    solid = box_part((2.0, 0.0, 0.0), (3.6, 1.6, 1.6), ClassId.FURNITURE, 2, "solid")
    occ = voxelize_scene(SemanticScene([shell, solid], FLOOR), disk_cache=False)
    centres = occ.grid.centers()
    core_shell = np.all((centres > [0.4, 0.4, 0.4]) & (centres < [1.2, 1.2, 1.2]), axis=-1)
    core_solid = np.all((centres > [2.4, 0.4, 0.4]) & (centres < [3.2, 1.2, 1.2]), axis=-1)
    assert (occ.labels[core_shell] == 0).all()
    assert (occ.labels[core_solid] == ClassId.FURNITURE).all()
    vols = occ.class_volumes()
    assert vols["furniture"] == pytest.approx(1.6**3, rel=0.25)
    assert vols["wall"] == pytest.approx(6 * 1.6**2 * 0.08, rel=0.3)  # one layer per face


def test_scene_grid_is_world_aligned_and_covers_the_bounds():
    scene = box_room_scene()
    occ = voxelize_scene(scene, disk_cache=False)
    assert np.allclose(occ.grid.rotation, np.eye(3)) and occ.grid.voxel_size == pytest.approx(0.08)
    lo, hi = scene.bounds
    assert np.all(occ.grid.origin <= lo - 0.08 + 1e-9)
    assert np.all(occ.grid.origin + occ.grid.extent >= hi + 0.08 - 1e-9)
    assert not occ.labels.flags.writeable
    assert {int(c) for c in np.unique(occ.labels)} == {0} | scene.class_ids()


def test_memory_and_disk_cache_return_the_same_grid(tmp_path):
    scene = box_room_scene(furnished=False)
    first = voxelize_scene(scene, cache_dir=tmp_path)
    assert voxelize_scene(scene, cache_dir=tmp_path).labels is first.labels  # memory hit
    files = list((tmp_path / "voxels").glob("*.npz"))
    assert len(files) == 1
    vcache.memory_clear()
    from_disk = voxelize_scene(scene, cache_dir=tmp_path)
    assert from_disk.labels is not first.labels
    np.testing.assert_array_equal(from_disk.labels, first.labels)
    assert from_disk.grid == first.grid
    # A different geometry is a different key, never a stale hit.
    other = box_room_scene(furnished=False, size=(4.0, 4.0))
    assert voxelize_scene(other, cache_dir=tmp_path).grid.shape != first.grid.shape


def test_corrupt_disk_entry_is_recomputed(tmp_path, caplog):
    scene = box_room_scene(furnished=False)
    good = voxelize_scene(scene, cache_dir=tmp_path).labels.copy()
    vcache.memory_clear()
    (path,) = list((tmp_path / "voxels").glob("*.npz"))
    path.write_bytes(b"not an npz")
    with caplog.at_level("WARNING"):
        again = voxelize_scene(scene, cache_dir=tmp_path)
    assert "unreadable" in caplog.text
    np.testing.assert_array_equal(again.labels, good)


def test_bad_voxel_size_raises():
    with pytest.raises(ValueError, match="voxel_size"):
        voxelize_scene(box_room_scene(furnished=False), voxel_size=0.0)
