"""Procedural streets: seeding and splits, the road network, the ground truth and its fast paths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpocc_env.core.classes import OUTDOOR_DYNAMIC_CLASSES, OutdoorClassId
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.scenes.procedural.primitives import Geom, box
from gpocc_env.scenes.streets import (
    EgoGridConfig,
    EgoGroundTruth,
    generate_streets,
    street_grid,
    streets_for_split,
)
from gpocc_env.scenes.streets.actors import TEMPLATES, points_in_actors, points_in_actors_reference
from gpocc_env.scenes.streets.ground_truth import (
    axis_aligned_box_voxels,
    rasterize_actors,
    shape_voxels,
    static_labels_reference,
    voxelize_shapes,
)
from gpocc_env.scenes.streets.network import Polyline, RoadNetwork, fillet_polyline


@pytest.fixture(scope="module")
def streets():
    return generate_streets(100_003)


def test_same_seed_same_streets_and_splits_disjoint(streets):
    again = generate_streets(100_003)
    assert len(again.shapes) == len(streets.shapes)
    for (c0, k0, g0), (c1, k1, g1) in zip(streets.shapes, again.shapes, strict=True):
        assert c0 == c1 and k0 == k1 and np.array_equal(g0.vertices, g1.vertices)
    assert np.array_equal(again.traffic.poses(3.0), streets.traffic.poses(3.0))
    assert streets.name == "streets-val-00003"
    assert streets_for_split("test", 0).name == "streets-test-00000"
    other = generate_streets(100_004)
    assert not np.array_equal(other.network.xs, streets.network.xs)


def test_few_meshes_with_outdoor_classes(streets):
    parts = streets.scene.parts
    assert len(parts) == len({p.class_id for p in parts}) <= 16  # one merged mesh per class
    assert all(p.class_set == "outdoor" for p in parts)
    have = {p.class_id for p in parts}
    for c in (
        OutdoorClassId.DRIVEABLE_SURFACE,
        OutdoorClassId.SIDEWALK,
        OutdoorClassId.MANMADE,
        OutdoorClassId.VEGETATION,
    ):
        assert int(c) in have


def test_every_class_appears_over_a_few_seeds():
    seen: set[int] = set()
    for seed in range(6):
        s = generate_streets(seed)
        seen |= {c for c, _, _ in s.shapes}
        seen |= {TEMPLATES[a.template].class_id for a in s.traffic.actors}
    assert seen == set(range(1, 17)), sorted(set(range(1, 17)) - seen)


def test_traffic_moves_along_its_lane(streets):
    net = streets.network
    vehicles = [k for k, a in enumerate(streets.traffic.actors) if a.template != "pedestrian"]
    p0, p1 = streets.traffic.poses(0.0), streets.traffic.poses(0.5)
    for k in vehicles:
        assert net.on_road(p0[k : k + 1, :2])[0] and net.on_road(p1[k : k + 1, :2])[0]
        step = np.hypot(*(p1[k, :2] - p0[k, :2]))
        speed = streets.traffic.actors[k].speed
        assert step == pytest.approx(0.5 * speed, rel=0.05)  # a turn's arc is a little longer than its chord
    checked = 0
    for x, y, yaw in streets.traffic.poses(7.0)[vehicles]:
        # away from the intersections a vehicle is half a lane right of its road's centreline
        j = int(np.argmin(np.abs(net.ys - y)))
        i = int(np.argmin(np.abs(net.xs - x)))
        if abs(y - net.ys[j]) <= net.half_width and abs(x - net.xs[i]) > net.half_width + 5.0:
            assert y - net.ys[j] == pytest.approx(-math.copysign(net.lane_width / 2, math.cos(yaw)), abs=1e-6)
            checked += 1
        elif abs(x - net.xs[i]) <= net.half_width and abs(y - net.ys[j]) > net.half_width + 5.0:
            assert x - net.xs[i] == pytest.approx(math.copysign(net.lane_width / 2, math.sin(yaw)), abs=1e-6)
            checked += 1
    assert checked >= 3


def test_lane_path_keeps_right_and_turns_smoothly():
    net = RoadNetwork(np.array([0.0, 50.0]), np.array([0.0, 50.0]), 3.5)
    path = net.lane_path([(0, 0), (1, 0), (1, 1)])  # east, then a left turn north
    (x, y), heading = path.at(20.0)
    assert y == pytest.approx(-1.75) and heading == pytest.approx(0.0, abs=1e-9)  # right of an eastbound road
    (x, y), heading = path.at(path.length - 5.0)
    assert x == pytest.approx(51.75) and heading == pytest.approx(math.pi / 2, abs=1e-6)
    h = path.at(np.arange(0.0, path.length, 0.5))[1]
    assert np.max(np.abs(np.diff(np.unwrap(h)))) < math.radians(10.0)  # no kink at the corner


def test_fillet_and_polyline_against_references():
    pts = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    arc = fillet_polyline(pts, 4.0)
    centre = np.array([6.0, 4.0])  # tangent length 4 at a right angle: radius 4
    on_arc = arc[1:-1]
    assert np.allclose(np.linalg.norm(on_arc - centre, axis=1), 4.0)
    line = Polyline.from_points(np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]]), step=0.5)
    s = np.array([0.0, 1.2, 3.0, 5.5, 7.0, 9.0])
    xy, heading = line.at(s)
    ref_x = np.interp(np.clip(s, 0, 7), [0, 3, 7], [0, 3, 3])
    ref_y = np.interp(np.clip(s, 0, 7), [0, 3, 7], [0, 0, 4])
    assert np.allclose(xy[:, 0], ref_x, atol=1e-12) and np.allclose(xy[:, 1], ref_y, atol=1e-12)
    assert np.allclose(heading[[1, 4]], [0.0, math.pi / 2])


def test_box_fast_path_matches_the_voxelizer():
    grid = VoxelGridSpec(np.array([-3.0, -3.0, -1.25]), 0.5, (12, 12, 8))
    rng = np.random.default_rng(0)
    for _ in range(30):
        lo = rng.uniform(-2.5, 1.0, 3)
        hi = lo + rng.uniform(0.1, 2.5, 3)
        solid = box(tuple(lo), tuple(hi))
        fast = axis_aligned_box_voxels(solid, grid, "solid")
        assert np.array_equal(np.sort(fast), np.sort(shape_voxels(solid, grid, "solid")))
        for shell in (solid, box(tuple(lo), (hi[0], hi[1], lo[2] + 0.3))):  # a thick and a thin shell
            fast = axis_aligned_box_voxels(shell, grid, "shell")
            assert np.array_equal(np.sort(fast), np.sort(shape_voxels(shell, grid, "shell")))
    turned = Geom(
        box((0, 0, 0), (1, 1, 1)).vertices @ np.array([[0.8, -0.6, 0], [0.6, 0.8, 0], [0, 0, 1.0]]).T,
        box((0, 0, 0), (1, 1, 1)).faces,
    )
    assert axis_aligned_box_voxels(turned, grid, "solid") is None


def test_ground_is_one_layer_and_the_ego_grid_samples_it(streets):
    grid = street_grid(streets.scene.bounds[:, :2])
    labels = voxelize_shapes(streets.shapes, grid)
    road_layer = int(np.floor((0.0 - grid.origin[2]) / grid.voxel_size))
    road = labels == int(OutdoorClassId.DRIVEABLE_SURFACE)
    assert road.any() and np.all(np.flatnonzero(road.any(axis=(0, 1))) == road_layer)
    gt = EgoGroundTruth(grid, labels)
    x, y = streets.network.xs[1] + 1.75, streets.network.ys[0] + 20.0
    ego = EgoGridConfig().spec(x, y, 0.7)
    assert np.array_equal(gt.static_labels(ego), static_labels_reference(grid, labels, ego))
    assert (gt.static_labels(ego) == int(OutdoorClassId.DRIVEABLE_SURFACE)).any()


def test_ego_grid_presets_and_placement():
    paper = EgoGridConfig(shape=(200, 200, 16))
    spec = paper.spec(10.0, 5.0, math.pi / 2)
    centres = spec.centers()
    lo = centres.reshape(-1, 3).min(axis=0)
    hi = centres.reshape(-1, 3).max(axis=0)
    assert np.allclose(lo[:2], [10.0 - 49.75, 5.0 - 49.75]) and np.allclose(
        hi[:2], [10.0 + 49.75, 5.0 + 49.75]
    )
    assert lo[2] == pytest.approx(1.84 - 5.0 + 0.25) and hi[2] == pytest.approx(1.84 + 3.0 - 0.25)
    assert np.allclose(spec.rotation[:, 0], [0.0, 1.0, 0.0], atol=1e-12)  # axis 0 is the heading
    with pytest.raises(ValueError, match="z_range"):
        EgoGridConfig(shape=(10, 10, 8))


def test_actor_rasterisation_against_reference():
    grid = EgoGridConfig(shape=(28, 28, 16)).spec(0.0, 0.0, 0.3)
    templates = [TEMPLATES["car"], TEMPLATES["bus"], TEMPLATES["pedestrian"]]
    poses = np.array([[3.0, 1.0, 0.4], [-3.0, -2.0, 2.0], [2.0, -4.5, -1.0]])
    idx, cls = rasterize_actors(grid, templates, poses)
    got = np.zeros(grid.num_voxels, np.uint8)
    got[idx] = cls
    centres = grid.centers().reshape(-1, 3)
    ref = points_in_actors_reference(centres, templates, poses)
    assert np.array_equal(got, ref) and set(np.unique(ref)) == {0, 4, 3, 7}
    assert np.array_equal(points_in_actors(centres, templates, poses), ref)
    assert all(c in OUTDOOR_DYNAMIC_CLASSES for c in (4, 3, 7))


def test_traffic_state_holds_behind_a_blocker_and_moves_when_clear(streets):
    from gpocc_env.scenes.streets.actors import TrafficState

    state = TrafficState(streets.traffic)
    k = next(i for i, a in enumerate(streets.traffic.actors) if a.template == "car")
    actor = streets.traffic.actors[k]
    (x, y), yaw = actor.path.at(actor.s0 + 6.0)  # a parked "ego" 6 m ahead on its lane
    ego = np.array([x, y, 2.3, 0.95, yaw])
    s0 = state.s[k]
    for _ in range(5):
        state.advance(0.1, ego)
    assert state.s[k] == s0
    lone = TrafficState(type(streets.traffic)([actor]))  # alone on the streets, nothing blocks it
    lone.advance(0.5, None)
    assert lone.s[0] == pytest.approx(actor.s0 + 0.5 * actor.speed)
    lone.advance(0.5, ego + np.array([50.0, 50.0, 0, 0, 0]))  # an ego far away does not stop it either
    assert lone.s[0] == pytest.approx(actor.s0 + actor.speed)


def test_traffic_state_matches_its_reference(streets):
    from gpocc_env.scenes.streets.actors import TrafficState, traffic_state_reference_step

    state = TrafficState(streets.traffic)
    k = next(i for i, a in enumerate(streets.traffic.actors) if a.template == "car")
    (x, y), yaw = streets.traffic.actors[k].path.at(streets.traffic.actors[k].s0 + 6.0)
    ego = np.array([x, y, 2.3, 0.95, yaw])
    for step in range(6):
        ref = traffic_state_reference_step(state, 0.5, ego if step % 2 == 0 else None)
        state.advance(0.5, ego if step % 2 == 0 else None)
        assert np.allclose(state.s, ref)
    poses = state.poses()
    for a, s, p in zip(streets.traffic.actors, state.s, poses, strict=True):
        xy, heading = a.path.at(s % a.path.length if a.loop else s)
        assert np.allclose(p[:2], xy) and np.isclose(p[2], heading)
