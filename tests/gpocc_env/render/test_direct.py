"""The direct draw path: its camera maths against pyrender's, its images against the pyrender path."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest
import trimesh
from scipy.ndimage import maximum_filter, minimum_filter

from gpocc_env.core.camera import CameraIntrinsics, look_at_pose, pose_from_yaw_pitch
from gpocc_env.core.classes import ClassId
from gpocc_env.render import RenderConfig, SceneRenderer
from gpocc_env.render import renderer as renderer_module
from gpocc_env.render.demo_room import box_room_scene
from gpocc_env.render.direct import projection_matrix
from gpocc_env.scenes import load_bundled_scene

MODES = ("rgb", "depth", "labels")


def test_projection_matrix_is_pyrenders_intrinsics_camera():
    import pyrender

    intr = CameraIntrinsics(fx=100.0, fy=90.0, cx=40.0, cy=85.0, width=128, height=96)
    cam = pyrender.IntrinsicsCamera(fx=100.0, fy=90.0, cx=40.0, cy=85.0, znear=0.05, zfar=20.0)
    np.testing.assert_allclose(projection_matrix(intr, 0.05, 20.0), cam.get_projection_matrix(128, 96))


def test_direct_depth_is_the_analytic_z_depth_of_a_wall():
    # Looking straight at the +x wall of the empty box room (inner face at x = 5) from x = 2: every
    # pixel that sees the wall has z-depth 3 exactly (the clip-space w, interpolated), and the
    # floor / ceiling pixels are nearer than the wall.
    pose = pose_from_yaw_pitch([2.0, 2.0, 1.3], 0.0, 0.0)
    with SceneRenderer(
        box_room_scene(furnished=False), RenderConfig(width=32, height=32, hfov_deg=60.0)
    ) as r:
        out = r.render(pose, MODES)
    wall = out.labels == ClassId.WALL
    assert wall.mean() > 0.5 and out.depth.dtype == np.float32
    np.testing.assert_allclose(out.depth[wall], 3.0, atol=1e-5)
    assert (out.depth[~wall] > 0).all() and (out.depth[~wall] <= 3.0 + 1e-5).all()


def test_direct_depth_is_zero_beyond_zfar():
    pose = pose_from_yaw_pitch([2.0, 2.0, 1.3], 0.0, 0.0)
    config = RenderConfig(width=32, height=32, hfov_deg=60.0, zfar=2.5)  # the wall at 3 m is clipped
    with SceneRenderer(box_room_scene(furnished=False), config) as r:
        out = r.render(pose, MODES)
    centre = out.depth[12:20, 12:20]
    assert (centre == 0).all() and (out.labels[12:20, 12:20] == 0).all()


def _interior(labels: np.ndarray) -> np.ndarray:
    """Pixels whose 3x3 neighbourhood has one class (away from class edges and silhouettes)."""
    return maximum_filter(labels, size=3) == minimum_filter(labels, size=3)


def _compare_backends(scene, poses, config: RenderConfig) -> None:
    direct = SceneRenderer(scene, config)
    pyr = SceneRenderer(scene, dataclasses.replace(config, backend="pyrender"))
    try:
        for pose in poses:
            a, b = direct.render(pose, MODES), pyr.render(pose, MODES)
            assert direct.backend == "direct"
            assert a.rgb.shape == b.rgb.shape and a.rgb.dtype == np.uint8
            assert a.depth.dtype == np.float32 and a.labels.dtype == np.uint8
            both = (a.depth > 0) & (b.depth > 0)
            assert ((a.depth > 0) != (b.depth > 0)).mean() < 0.005
            # Edges that pass exactly through a pixel centre may go either way (the direct pass
            # draws y-flipped, which mirrors the fill rule): a few silhouette pixels see another surface.
            close = np.isclose(a.depth[both], b.depth[both], atol=2e-3, rtol=1e-3)
            assert close.mean() > 0.995, close.mean()
            assert (a.labels == b.labels).mean() >= 0.99
            inner = _interior(a.labels) & _interior(b.labels)
            assert inner.mean() > 0.5
            diff = np.abs(a.rgb.astype(int) - b.rgb.astype(int)).max(axis=-1)[inner]
            # pyrender's colour pass is 4x multisampled, the direct pass is not: only texture and
            # shading edges inside a class may differ.
            assert np.median(diff) <= 1 and diff.mean() < 2.0 and (diff > 12).mean() < 0.05, (
                diff.mean(),
                (diff > 12).mean(),
            )
    finally:
        direct.close()
        pyr.close()


def test_direct_path_matches_pyrender_path_on_a_furnished_room():
    poses = [
        pose_from_yaw_pitch([1.2, 1.9, 1.25], 0.35, -0.25),
        look_at_pose([4.0, 3.2, 2.0], [3.5, 1.9, 0.7]),
    ]
    _compare_backends(
        box_room_scene(furnished=True), poses, RenderConfig(width=96, height=64, hfov_deg=100.0)
    )


def test_direct_path_matches_pyrender_path_on_a_textured_scene():
    scene = load_bundled_scene("studio")
    assert any(b.texture is not None for b in SceneRenderer(scene).merged.color_batches)
    lo, hi = scene.bounds
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, scene.floor_z + 1.3])
    poses = [pose_from_yaw_pitch(centre, yaw, -0.4) for yaw in (0.0, 2.1, 4.2)]
    _compare_backends(scene, poses, RenderConfig())


def test_direct_path_falls_back_to_pyrender_with_a_warning(monkeypatch, caplog):
    def broken(*args, **kwargs):
        raise RuntimeError("no GL 3.3 here")

    monkeypatch.setattr(renderer_module, "DirectPass", broken)
    pose = pose_from_yaw_pitch([2.5, 2.0, 1.3], 0.7, -0.1)
    with caplog.at_level(logging.WARNING), SceneRenderer(box_room_scene()) as r:
        out = r.render(pose, ("depth", "labels"))
        assert r.backend == "pyrender"
    assert "direct render path unavailable" in caplog.text and "no GL 3.3 here" in caplog.text
    assert (out.depth > 0).all() and out.labels.max() > 0


@pytest.mark.parametrize(
    ("config", "expected"),
    [
        (RenderConfig(), "direct"),
        (RenderConfig(backend="pyrender"), "pyrender"),
        (RenderConfig(lighting="headlight"), "pyrender"),  # the direct path has no PBR shader
    ],
)
def test_backend_in_use(config, expected):
    assert SceneRenderer(box_room_scene(), config).backend == expected


def test_texture_orientation_matches_pyrender():
    # A wall filling the view with a four-quadrant texture: a flipped or transposed upload swaps colours.
    from PIL import Image

    from gpocc_env.scenes.scene import ScenePart, SemanticScene

    image = np.zeros((64, 64, 3), dtype=np.uint8)
    image[:32, :32], image[:32, 32:], image[32:, :32], image[32:, 32:] = (
        (230, 20, 20),
        (20, 230, 20),
        (20, 20, 230),
        (230, 230, 230),
    )
    corners = np.array([[3.0, 2.0, -1.0], [3.0, -2.0, -1.0], [3.0, -2.0, 3.0], [3.0, 2.0, 3.0]])
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(image))
    mesh = trimesh.Trimesh(corners, [[0, 1, 2], [0, 2, 3]], visual=visual, process=False)
    part = ScenePart(mesh=mesh, class_id=ClassId.WALL, instance_id=1, kind="shell", name="poster")
    scene = SemanticScene(parts=[part], floor_polygons=[np.array([[0, 0], [1, 0], [1, 1]])], name="poster")
    assert SceneRenderer(scene).merged.color_batches[0].texture is not None
    pose = look_at_pose([0.0, 0.0, 1.0], [3.0, 0.0, 1.0])
    with (
        SceneRenderer(scene) as direct,
        SceneRenderer(scene, RenderConfig(backend="pyrender")) as pyr,
    ):
        a, b = direct.render(pose, ("rgb",)).rgb, pyr.render(pose, ("rgb",)).rgb
    # Quadrant centres (away from the colour boundaries, which the multisampled pass blurs).
    for v in (32, 96):
        for u in (32, 96):
            np.testing.assert_allclose(a[v, u].astype(int), b[v, u].astype(int), atol=3)
    assert len({tuple(a[v, u]) for v in (32, 96) for u in (32, 96)}) == 4


def test_frustum_culling_leaves_the_image_unchanged():
    scene = load_bundled_scene("apartment")
    lo, hi = scene.bounds
    rng = np.random.default_rng(0)
    culled = SceneRenderer(scene, RenderConfig(cull_tile_m=1.0))
    full = SceneRenderer(scene, RenderConfig(cull_tile_m=None))
    try:
        for _ in range(6):
            centre = [
                rng.uniform(lo[0] + 1, hi[0] - 1),
                rng.uniform(lo[1] + 1, hi[1] - 1),
                scene.floor_z + 1.4,
            ]
            pose = pose_from_yaw_pitch(centre, rng.uniform(-np.pi, np.pi), rng.uniform(-0.4, 0.1))
            a, b = culled.render(pose, MODES), full.render(pose, MODES)
            np.testing.assert_array_equal(a.rgb, b.rgb)
            np.testing.assert_array_equal(a.depth, b.depth)
            np.testing.assert_array_equal(a.labels, b.labels)
        soups = [s for _, s, _ in culled._gl.direct._vaos]
        assert sum(len(s.first) for s in soups) > 10  # the apartment spans many 1 m cells
    finally:
        culled.close()
        full.close()
