"""Atomic writes: a failed or concurrent write never leaves a partial file or another writer's temporary."""

from __future__ import annotations

import os

import pytest

from gpocc_env.core.files import atomic_path, atomic_write_text, temp_path_for


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = atomic_write_text(tmp_path / "report.md", "old")
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        tmp.write_text("half of the new")
        assert path.read_text() == "old"  # nothing is replaced before the write finished
        raise RuntimeError("killed mid-write")
    assert path.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["report.md"]
    atomic_write_text(path, "new")
    assert path.read_text() == "new" and sorted(p.name for p in tmp_path.iterdir()) == ["report.md"]


def test_temporary_names_are_unique_per_call_and_keep_the_suffix(tmp_path):
    a, b = temp_path_for(tmp_path / "model.zip"), temp_path_for(tmp_path / "model.zip")
    assert a != b and a.parent == tmp_path and a.suffix == ".zip" and str(os.getpid()) in a.name


def test_save_scene_failing_midway_keeps_the_saved_scene(tmp_path, monkeypatch):
    import gpocc_env.scenes.io as io
    from gpocc_env.scenes import load_scene, save_scene
    from tests.gpocc_env.agent.fake_scenes import box_room

    scene = box_room(size=(3.0, 3.0))
    glb, sidecar = save_scene(scene, tmp_path / "room")
    before = glb.read_bytes(), sidecar.read_text()

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(io, "atomic_write_text", broken)  # the GLB is written, the sidecar fails
    with pytest.raises(OSError, match="disk full"):
        save_scene(box_room(size=(4.0, 3.0)), tmp_path / "room")
    assert sidecar.read_text() == before[1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["room.glb", "room.json"]  # no temporary left
    assert len(load_scene(tmp_path / "room").parts) == len(scene.parts)
