"""The procedural generator: determinism, class coverage, plausible geometry, walkable layouts."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from gpocc_env.core.classes import ClassId
from gpocc_env.scenes import SPLITS, GeneratorConfig, generate_scene, save_scene, scene_for_split
from gpocc_env.scenes.procedural.freespace import room_is_walkable
from gpocc_env.scenes.procedural.layout import Rect, sample_layout


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_same_seed_same_bytes_and_different_seeds_differ(tmp_path):
    digests = []
    for run, seed in enumerate((7, 7, 8)):
        glb, sidecar = save_scene(generate_scene(seed), tmp_path / f"run{run}" / "scene")
        digests.append((_digest(glb), _digest(sidecar)))
    assert digests[0] == digests[1]
    assert digests[0][0] != digests[2][0] and digests[0][1] != digests[2][1]


def test_class_coverage_across_train_split():
    seen: dict[int, int] = {}
    for index in range(30):
        for class_id in scene_for_split("train", index).class_ids():
            seen[class_id] = seen.get(class_id, 0) + 1
    assert set(seen) == set(range(1, 12)), f"missing classes: {set(range(1, 12)) - set(seen)}"


def test_splits_are_disjoint_and_named():
    ranges = list(SPLITS.values())
    for i, a in enumerate(ranges):
        for b in ranges[i + 1 :]:
            assert a.stop <= b.start or b.stop <= a.start
    scene = scene_for_split("val", 3)
    assert scene.name == "proc-val-00003" and scene.metadata["seed"] == SPLITS["val"][3]
    with pytest.raises(ValueError, match="unknown split 'dev'"):
        scene_for_split("dev", 0)
    with pytest.raises(ValueError, match="out of range"):
        scene_for_split("test", len(SPLITS["test"]))


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4, 5])
def test_scene_geometry_is_plausible(seed):
    scene = generate_scene(seed)
    height = scene.metadata["height"]
    assert 2.5 <= height <= 3.2
    assert scene.floor_z == 0.0
    for room in scene.metadata["rooms"]:
        x0, y0, x1, y1 = room["rect"]
        assert min(x1 - x0, y1 - y0) >= 2.9 and max(x1 - x0, y1 - y0) <= 8.0 + 1e-9
    lo, hi = scene.bounds
    assert lo[2] == pytest.approx(-0.1) and hi[2] == pytest.approx(height + 0.1, abs=1e-6)
    faces = sum(len(p.mesh.faces) for p in scene.parts)
    assert faces < 40_000
    for part in scene.parts:
        if part.kind == "solid":
            assert part.mesh.is_watertight, part.name
            assert part.mesh.bounds[0, 2] >= -1e-6 and part.mesh.bounds[1, 2] <= height + 1e-6, part.name
        expected_kind = "shell" if part.class_id in (1, 2, 3, 4) else "solid"
        assert part.kind == expected_kind, part.name
    # Instance ids: the parts of one object share one id and one class.
    by_instance: dict[int, set[int]] = {}
    for part in scene.parts:
        by_instance.setdefault(part.instance_id, set()).add(part.class_id)
    assert all(len(classes) == 1 for classes in by_instance.values())


def test_furniture_stays_inside_rooms_and_off_door_gaps():
    for seed in range(8):
        scene = generate_scene(seed)
        door_centres = np.array(
            [
                [(d["u0"] + d["u1"]) / 2, d["coord"]]
                if d["axis"] == 0
                else [d["coord"], (d["u0"] + d["u1"]) / 2]
                for d in scene.metadata["doors"]
            ]
        )
        for part in scene.parts:
            if part.kind != "solid" or part.mesh.bounds[0, 2] > 0.05:
                continue  # only things standing on the floor
            centre = part.mesh.bounds.mean(axis=0)[:2]
            assert scene.contains_xy(centre[None])[0], f"seed {seed}: {part.name} outside the floor"
            if len(door_centres):
                lo, hi = part.mesh.bounds[:, :2]
                inside = np.all((door_centres > lo - 0.2) & (door_centres < hi + 0.2), axis=1)
                assert not inside.any(), f"seed {seed}: {part.name} blocks a door"


def test_floor_polygons_connect_rooms_through_doors():
    scene = generate_scene(4)  # a 4-room layout
    assert len(scene.metadata["rooms"]) >= 2
    for door in scene.metadata["doors"]:
        mid = (door["u0"] + door["u1"]) / 2
        across = np.linspace(-0.2, 0.2, 9)
        pts = (
            np.stack([np.full(9, mid), door["coord"] + across], 1)
            if door["axis"] == 0
            else np.stack([door["coord"] + across, np.full(9, mid)], 1)
        )
        assert scene.contains_xy(pts).all()


def test_every_layout_is_walkable_between_doors():
    config = GeneratorConfig()
    rng = np.random.default_rng(0)
    layout = sample_layout(rng, config)
    room = layout.rooms[0]
    interior = room.rect.shrunk(0.05)
    assert room_is_walkable(interior, [], [], config.agent_radius)
    # A wall of furniture cutting the room in two disconnects it.
    x_mid = (interior.x0 + interior.x1) / 2
    blocker = Rect(x_mid - 0.3, interior.y0, x_mid + 0.3, interior.y1)
    left_door = Rect(interior.x0 - 0.1, interior.y0 + 0.5, interior.x0 + 0.05, interior.y0 + 1.4)
    right_door = Rect(interior.x1 - 0.05, interior.y0 + 0.5, interior.x1 + 0.1, interior.y0 + 1.4)
    assert room_is_walkable(interior, [left_door, right_door], [], config.agent_radius)
    assert not room_is_walkable(interior, [left_door, right_door], [blocker], config.agent_radius)


def test_multi_room_layouts_and_textures_appear():
    counts = set()
    textured = 0
    for seed in range(12):
        scene = generate_scene(seed)
        counts.add(len(scene.metadata["rooms"]))
        textured += sum(p.mesh.visual.kind == "texture" for p in scene.parts)
        if seed == 0:
            assert any(p.class_id == ClassId.WINDOW for p in scene.parts)
    assert counts == {1, 2, 3, 4}
    assert textured > 0


def test_config_checks():
    with pytest.raises(ValueError, match="unknown keys \\['rooms'\\]"):
        GeneratorConfig.from_dict({"rooms": 3})
    with pytest.raises(ValueError, match="height"):
        GeneratorConfig(height=(3.0, 2.0))
    assert GeneratorConfig.from_dict({"height": [2.6, 2.8]}).height == (2.6, 2.8)
    single = GeneratorConfig(room_count_weights=(1.0, 0.0, 0.0, 0.0))
    assert len(generate_scene(3, single).metadata["rooms"]) == 1
    with pytest.raises(ValueError, match="non-negative int"):
        generate_scene(-1)


def _walkable_components(scene, radius: float, cell: float = 0.05):
    """Label the floor cells an agent of ``radius`` can stand on (solid parts below 1 m block it)."""
    from scipy import ndimage

    lo, hi = scene.bounds[:, :2]
    xs = np.arange(lo[0] + cell / 2, hi[0], cell)
    ys = np.arange(lo[1] + cell / 2, hi[1], cell)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    floor = scene.contains_xy(np.stack([gx.ravel(), gy.ravel()], 1)).reshape(gx.shape)
    free = ndimage.distance_transform_edt(floor) * cell >= radius
    for part in scene.parts:
        if part.kind == "solid" and part.mesh.bounds[0, 2] < 1.0:
            (x0, y0, _), (x1, y1, _) = part.mesh.bounds
            free &= ~((gx > x0 - radius) & (gx < x1 + radius) & (gy > y0 - radius) & (gy < y1 + radius))
    labels, _ = ndimage.label(free)
    return labels, xs, ys


@pytest.mark.parametrize("seed", [0, 1, 4, 5, 9, 10])
def test_agent_can_walk_between_all_rooms(seed):
    scene = generate_scene(seed)
    labels, xs, ys = _walkable_components(scene, radius=0.18)
    reached = set()
    for room in scene.metadata["rooms"]:
        x0, y0, x1, y1 = room["rect"]
        inside = labels[np.ix_((xs > x0) & (xs < x1), (ys > y0) & (ys < y1))]
        ids, counts = np.unique(inside[inside > 0], return_counts=True)
        assert len(ids), f"seed {seed}: room {room['index']} has no walkable floor"
        reached.add(int(ids[np.argmax(counts)]))
    assert len(reached) == 1, f"seed {seed}: rooms' main walkable areas are not connected"
