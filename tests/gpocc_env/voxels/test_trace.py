"""The GL frame trace against its numpy twin (the reference) and the oracle mapper used alone."""

from __future__ import annotations

import numpy as np
import pytest

from gpocc_env.core.camera import pose_from_yaw_pitch
from gpocc_env.core.frame import Frame
from gpocc_env.envs.coverage import CoverageTracker
from gpocc_env.envs.topdown import obstacle_and_explored, z_band_slice
from gpocc_env.mappers.oracle import OracleMapper
from gpocc_env.render import SceneRenderer
from gpocc_env.scenes import load_bundled_scene
from gpocc_env.voxels import voxelize_scene
from gpocc_env.voxels.trace import NumpyVoxelTrace, RayCastConfig, TraceSpec, assign_by_priority

RAYCAST = RayCastConfig()


@pytest.fixture(scope="module")
def setup():
    scene = load_bundled_scene("studio")
    occ = voxelize_scene(scene)
    lo, hi = scene.bounds
    rng = np.random.default_rng(0)
    poses = [
        pose_from_yaw_pitch(
            [
                rng.uniform(lo[0] + 0.8, hi[0] - 0.8),
                rng.uniform(lo[1] + 0.8, hi[1] - 0.8),
                scene.floor_z + 1.4,
            ],
            rng.uniform(-np.pi, np.pi),
            rng.uniform(-0.5, 0.1),
        )
        for _ in range(12)
    ]
    return scene, occ, poses


def _run(setup, label_source: str, upload: bool = False):
    """Trace the poses on the GL side and in numpy; returns (renderer, GL trace, oracle, numpy trace, band).

    The numpy twin traces with the same spec (floor raster included); the oracle, used alone,
    traces the frames in a numpy trace of its own.
    """
    scene, occ, poses = setup
    tracker = CoverageTracker(scene, occ.grid, 0.05, 1.5)
    band = z_band_slice(occ.grid, scene.floor_z + 0.2, scene.floor_z + 1.5)
    spec = TraceSpec(
        occ.grid,
        RAYCAST,
        column_band=band,
        label_source=label_source,
        ground_truth=occ.labels if label_source == "ground_truth" else None,
        **tracker.trace_floor(),
    )
    renderer = SceneRenderer(scene)
    trace = renderer.voxel_trace(spec)
    assert trace is not None, "the GL voxel trace needs GL 4.3 (llvmpipe has 4.5)"
    reference = NumpyVoxelTrace(spec)
    oracle = OracleMapper(label_source="image" if label_source == "none" else label_source)
    if label_source == "ground_truth":
        oracle.attach_ground_truth(occ.grid, occ.labels)
    oracle.reset(occ.grid)
    for pose in poses:
        out = renderer.render(pose, ("rgb", "depth", "labels"), trace=None if upload else trace)
        if upload:
            trace.trace_images(out.depth, out.labels, pose)
        frame = Frame(out.rgb, out.depth, renderer.intrinsics, pose, out.labels)
        oracle.update([frame])
        reference.record_captured([frame])
    return renderer, trace, oracle, reference, band


@pytest.mark.parametrize("upload", [False, True])
def test_trace_matches_the_numpy_oracle_and_coverage(setup, upload):
    renderer, trace, oracle, reference, band = _run(setup, "image", upload)
    with renderer:
        observed_gl, observed_np = trace.observed(), oracle.observed()
        # Same float32 sample positions up to rounding at voxel faces.
        assert observed_np.sum() > 10_000
        assert (observed_gl ^ observed_np).sum() <= 1e-4 * observed_np.sum()
        labels_gl, labels_np = trace.labels(), oracle.labels()
        hit = (labels_gl > 0) | (labels_np > 0)
        assert hit.sum() > 2_000
        assert (labels_gl[hit] == labels_np[hit]).mean() > 0.999
        # The counters count exactly the 0 -> 1 transitions of the buffers.
        n_observed, n_explored = trace.counts()
        assert n_observed == observed_gl.sum()
        assert n_explored == trace.explored().sum()
        explored_np = reference.explored()
        assert abs(n_explored - explored_np.sum()) <= 2e-3 * explored_np.sum()
        assert reference.counts() == (observed_np.sum(), explored_np.sum())
        # The numpy twin with the same spec is the oracle's map.
        np.testing.assert_array_equal(reference.observed(), observed_np)
        np.testing.assert_array_equal(reference.labels(), labels_np)
        # Column rasters are the projection of the 3D buffers.
        occupied, observed_cols = trace.columns()
        occ_ref, _ = obstacle_and_explored(labels_gl, observed_gl, band)
        np.testing.assert_array_equal(occupied, occ_ref)
        np.testing.assert_array_equal(observed_cols, observed_gl.any(axis=2))


def test_trace_with_ground_truth_labels_matches_numpy_exactly_where_observed_agrees(setup):
    renderer, trace, oracle, _, _ = _run(setup, "ground_truth")
    with renderer:
        both = trace.observed() & oracle.observed()
        np.testing.assert_array_equal(trace.labels()[both], oracle.labels()[both])
        assert (trace.labels() > 0).sum() > 2_000


def test_coverage_only_trace_has_no_labels_and_reset_clears(setup):
    scene, occ, _ = setup
    renderer, trace, _, reference, _ = _run(setup, "none")
    tracker = CoverageTracker(scene, occ.grid, 0.05, 1.5)
    with renderer:
        assert trace.counts()[0] > 0 and not trace.labels().any()
        assert tracker.stats(trace).observed_m3 > 0
        for t in (trace, reference):
            t.reset()
            assert t.counts() == (0, 0)
            assert not t.observed().any() and not t.explored().any() and not t.labels().any()
        assert not any(c.any() for c in trace.columns())
        # The tracker reports the trace's counters.
        assert tracker.stats(trace).observed_m3 == 0.0


def test_trace_spec_rejects_bad_settings(setup):
    scene, occ, _ = setup
    tracker = CoverageTracker(scene, occ.grid, 0.05, 1.5)
    with pytest.raises(ValueError, match="ground_truth"):
        TraceSpec(
            occ.grid, RAYCAST, column_band=slice(2, 10), label_source="ground_truth", **tracker.trace_floor()
        )
    with pytest.raises(ValueError, match="label_source"):
        TraceSpec(occ.grid, RAYCAST, column_band=slice(2, 10), label_source="labels", **tracker.trace_floor())


def test_render_rejects_a_trace_of_another_renderer(setup):
    scene, occ, poses = setup
    tracker = CoverageTracker(scene, occ.grid, 0.05, 1.5)
    spec = TraceSpec(occ.grid, RAYCAST, column_band=slice(2, 10), **tracker.trace_floor())
    with SceneRenderer(scene) as a, SceneRenderer(scene) as b:
        trace = a.voxel_trace(spec)
        with pytest.raises(RuntimeError, match="another"):
            b.render(poses[0], ("depth",), trace=trace)


def test_a_voxel_keeps_its_highest_priority_class():
    from gpocc_env.core.classes import ClassId as C

    state = np.zeros(4, dtype=np.uint8)
    hits = np.array([1, 1, 2, 1, 2, 3])
    labels = np.array([C.WALL, C.OBJECTS, C.FLOOR, C.TABLE, C.FLOOR, C.CEILING], dtype=np.uint8)
    assign_by_priority(state, hits, labels)
    np.testing.assert_array_equal(state, [0, C.OBJECTS, C.FLOOR, C.CEILING])
    # A later frame raises a class, never lowers it.
    assign_by_priority(state, np.array([1, 2, 3]), np.array([C.WALL, C.CHAIR, C.CEILING], dtype=np.uint8))
    np.testing.assert_array_equal(state, [0, C.OBJECTS, C.CHAIR, C.CEILING])
