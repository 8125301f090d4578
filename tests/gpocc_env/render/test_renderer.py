"""SceneRenderer: depth of known planes, principal point, labels against ray casting, back-projection."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from gpocc_env.core.camera import (
    CameraIntrinsics,
    backproject_depth,
    look_at_pose,
    pixel_rays,
    pose_from_yaw_pitch,
)
from gpocc_env.core.classes import ClassId
from gpocc_env.render import RenderConfig, SceneRenderer
from gpocc_env.render.demo_room import box_part, box_room_scene
from gpocc_env.scenes.scene import ScenePart, SemanticScene


def _quad(corners: np.ndarray, class_id: int = ClassId.WALL) -> ScenePart:
    mesh = trimesh.Trimesh(np.asarray(corners, dtype=np.float64), [[0, 1, 2], [0, 2, 3]], process=False)
    return ScenePart(mesh=mesh, class_id=int(class_id), instance_id=1, kind="shell", name="quad")


def _scene(parts: list[ScenePart]) -> SemanticScene:
    return SemanticScene(parts=parts, floor_polygons=[np.array([[0, 0], [1, 0], [1, 1]])], name="test")


@pytest.fixture(scope="module")
def room() -> SemanticScene:
    return box_room_scene(furnished=True)


@pytest.fixture(scope="module")
def room_renderer(room):
    r = SceneRenderer(room)
    yield r
    r.close()


def _plane_z_depth(intr: CameraIntrinsics, pose: np.ndarray, p0: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Analytic z-depth of the plane through ``p0`` with normal ``n`` at every pixel centre."""
    rays = pixel_rays(intr, normalize=False) @ pose[:3, :3].T  # [H, W, 3] world, camera z = 1
    return ((p0 - pose[:3, 3]) @ n) / (rays @ n)


BACKENDS = ("direct", "pyrender")


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("modes", [("depth",), ("rgb", "depth"), ("depth", "labels")])
def test_depth_of_fronto_parallel_plane_is_its_distance(modes, backend):
    # A wall at x = 3 seen from x = 0.6 looking along +x: z-depth 2.4 at every pixel (not range).
    wall = _quad([[3.0, -20, -20], [3.0, 20, -20], [3.0, 20, 20], [3.0, -20, 20]])
    with SceneRenderer(_scene([wall]), RenderConfig(backend=backend)) as r:
        out = r.render(look_at_pose([0.6, 0.0, 1.0], [3.0, 0.0, 1.0]), modes)
        assert r.backend == backend
    assert out.depth.dtype == np.float32 and out.depth.shape == (128, 128)
    np.testing.assert_allclose(out.depth, 2.4, atol=2e-4)


@pytest.mark.parametrize("backend", BACKENDS)
def test_depth_of_oblique_plane_matches_ray_intersection(backend):
    n = np.array([np.cos(0.6), np.sin(0.6), 0.3])
    n /= np.linalg.norm(n)
    p0 = np.array([3.0, 0.2, 1.0])
    u = np.cross(n, [0, 0, 1.0])
    u /= np.linalg.norm(u)
    w = np.cross(n, u)
    corners = [p0 + 30 * (a * u + b * w) for a, b in [(-1, -1), (1, -1), (1, 1), (-1, 1)]]
    pose = pose_from_yaw_pitch([0.0, 0.0, 1.0], 0.2, 0.1)
    with SceneRenderer(_scene([_quad(corners)]), RenderConfig(zfar=50.0, backend=backend)) as r:
        depth = r.render(pose, ("depth",)).depth
        expected = _plane_z_depth(r.intrinsics, pose, p0, n)
    hit = (expected > 0.05) & (expected < 50.0)
    assert hit.mean() > 0.5  # the test sees the plane over most of the image
    np.testing.assert_array_equal(depth > 0, hit)
    np.testing.assert_allclose(depth[hit], expected[hit], rtol=2e-4, atol=1e-4)


@pytest.mark.parametrize("backend", BACKENDS)
def test_off_centre_principal_point_moves_the_image_as_the_pinhole_model_says(backend):
    # A small marker 2 m ahead, 0.3 m right and 0.2 m down (OpenCV camera): pixel (fx*0.15 + cx, fy*0.1 + cy).
    intr = CameraIntrinsics(fx=100.0, fy=90.0, cx=40.0, cy=85.0, width=128, height=128)
    pose = np.eye(4)  # camera at the origin looking along +z (world), image y = world y
    marker = box_part((0.27, 0.17, 1.99), (0.33, 0.23, 2.01), ClassId.OBJECTS, 1, "solid")
    backdrop = _quad([[-9, -9, 6.0], [9, -9, 6.0], [9, 9, 6.0], [-9, 9, 6.0]], ClassId.WALL)
    with SceneRenderer(_scene([marker, backdrop]), RenderConfig(intrinsics=intr, backend=backend)) as r:
        assert r.intrinsics == intr
        labels = r.render(pose, ("labels",)).labels
    vv, uu = np.nonzero(labels == ClassId.OBJECTS)
    assert len(uu) > 4
    # Pixel centres at (u + 0.5, v + 0.5): the marker's centroid is at the projected point.
    assert abs(uu.mean() + 0.5 - (100.0 * 0.15 + 40.0)) < 0.5
    assert abs(vv.mean() + 0.5 - (90.0 * 0.1 + 85.0)) < 0.5


def _ray_cast_labels(
    scene: SemanticScene, intr: CameraIntrinsics, pose: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Slow reference: class and z-depth of the first triangle hit through every pixel centre."""
    meshes = [p.mesh for p in scene.parts]
    face_class = np.concatenate([np.full(len(p.mesh.faces), p.class_id) for p in scene.parts])
    combined = trimesh.util.concatenate(meshes)
    rays = pixel_rays(intr, normalize=True).reshape(-1, 3) @ pose[:3, :3].T
    origins = np.broadcast_to(pose[:3, 3], rays.shape)
    intersector = trimesh.ray.ray_triangle.RayMeshIntersector(combined)
    tri, ray_idx, loc = intersector.intersects_id(origins, rays, multiple_hits=False, return_locations=True)
    labels = np.zeros(len(rays), dtype=np.int64)
    z = np.zeros(len(rays))
    labels[ray_idx] = face_class[tri]
    z[ray_idx] = (loc - pose[:3, 3]) @ pose[:3, 2]
    return labels.reshape(intr.height, intr.width), z.reshape(intr.height, intr.width)


@pytest.mark.parametrize("backend", BACKENDS)
def test_label_and_depth_images_match_ray_cast_scene(room, backend):
    pose = pose_from_yaw_pitch([1.2, 1.9, 1.25], 0.35, -0.25)
    with SceneRenderer(room, RenderConfig(width=96, height=64, hfov_deg=100.0, backend=backend)) as r:
        out = r.render(pose, ("rgb", "depth", "labels"))
        expected, expected_z = _ray_cast_labels(room, r.intrinsics, pose)
    assert out.labels.shape == (64, 96) and out.labels.dtype == np.uint8
    # Labels are class ids exactly (no blended colours between classes).
    assert set(np.unique(out.labels)) <= room.class_ids()
    agree = out.labels == expected
    # Only pixels whose centre lies on a class edge may disagree (rasterisation vs ray tie-breaks).
    assert (~agree).mean() < 0.005, f"{(~agree).sum()} pixels differ"
    assert len(set(np.unique(expected)) - set(np.unique(out.labels))) == 0
    np.testing.assert_allclose(out.depth[agree], expected_z[agree], atol=2e-3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_back_projected_depth_lands_on_the_mesh_surface(room, backend):
    room_renderer = SceneRenderer(room, RenderConfig(backend=backend))
    combined = trimesh.util.concatenate([p.mesh for p in room.parts])
    rng = np.random.default_rng(0)
    for modes in [("rgb", "depth"), ("depth", "labels")]:
        for pose in [
            pose_from_yaw_pitch([2.5, 2.0, 1.3], 1.9, -0.3),
            look_at_pose([4.0, 3.2, 2.0], [3.5, 1.9, 0.7]),
        ]:
            depth = room_renderer.render(pose, modes).depth
            pts, valid = backproject_depth(depth, room_renderer.intrinsics, pose)
            assert valid.mean() > 0.99  # a closed room: every pixel sees a surface
            sample = pts[rng.choice(len(pts), 400, replace=False)]
            _, dist, _ = trimesh.proximity.closest_point(combined, sample)
            assert dist.max() < 0.08, f"{modes}: a back-projected point is {dist.max():.3f} m off the mesh"
            assert np.median(dist) < 0.01
    room_renderer.close()


def test_rgb_is_lit_uint8_and_distinguishes_wall_orientations(room_renderer):
    pose = pose_from_yaw_pitch([2.5, 2.0, 1.3], 0.8, 0.0)
    out = room_renderer.render(pose, ("rgb",))
    assert out.rgb.shape == (128, 128, 3) and out.rgb.dtype == np.uint8
    assert out.depth is None and out.labels is None
    # Two walls meeting at a corner have the same albedo family but different shading.
    left, right = out.rgb[64, 5].astype(int), out.rgb[64, 122].astype(int)
    assert np.abs(left - right).sum() > 10


def test_headlight_lighting_renders_a_lit_image(room):
    pose = pose_from_yaw_pitch([2.5, 2.0, 1.3], 0.8, 0.0)
    with SceneRenderer(room, RenderConfig(width=64, height=64, lighting="headlight")) as r:
        out = r.render(pose, ("rgb", "depth"))
    assert out.rgb.dtype == np.uint8 and out.rgb.mean() > 20  # lit, not black
    assert (out.depth > 0).all()


def test_close_is_idempotent_and_render_after_close_recreates(room):
    r = SceneRenderer(room)
    pose = pose_from_yaw_pitch([2.5, 2.0, 1.3], 0.0, 0.0)
    first = r.render(pose, ("depth",)).depth
    r.close()
    r.close()
    again = r.render(pose, ("depth",)).depth
    np.testing.assert_array_equal(first, again)
    r.close()


def test_closing_one_renderer_leaves_another_working(room):
    a, b = SceneRenderer(room), SceneRenderer(room)
    pose = pose_from_yaw_pitch([2.5, 2.0, 1.3], 0.0, 0.0)
    before = b.render(pose, ("depth",)).depth
    a.render(pose, ("depth",))
    a.close()  # pyrender's own delete() would eglTerminate the shared display here
    np.testing.assert_array_equal(b.render(pose, ("depth",)).depth, before)
    c = SceneRenderer(room)
    c.render(pose, ("depth",))
    del c  # garbage-collected without close(): must not terminate the shared display either
    np.testing.assert_array_equal(b.render(pose, ("depth",)).depth, before)
    b.close()


@pytest.mark.parametrize(
    ("pose", "modes", "match"),
    [
        (np.eye(3), ("rgb",), "4x4"),
        (np.diag([1.0, 1.0, 2.0, 1.0]), ("rgb",), "rotation"),
        (np.eye(4), ("normals",), "subset"),
        (np.eye(4), (), "subset"),
        (np.eye(4), "rgb", "string"),
    ],
)
def test_bad_render_arguments_raise_clear_errors(room_renderer, pose, modes, match):
    with pytest.raises(ValueError, match=match):
        room_renderer.render(pose, modes)


def test_render_batch_matches_render(room_renderer):
    poses = [pose_from_yaw_pitch([2.5, 2.0, 1.3], y, 0.0) for y in (0.0, 2.0)]
    batch = room_renderer.render_batch(poses, ("depth",))
    for p, res in zip(poses, batch, strict=True):
        np.testing.assert_array_equal(res.depth, room_renderer.render(p, ("depth",)).depth)
