"""Bad input is refused where it enters, naming its source and the likely cause; sizes are bounded."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import trimesh

import gpocc_env  # noqa: F401  (registers the ids)
from gpocc_env.agent.collision import obstacle_raster
from gpocc_env.agent.config import AgentConfig
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.envs.config import CameraConfig, ExploreConfig, ObservationConfig
from gpocc_env.envs.coverage import CoverageTracker
from gpocc_env.envs.observations import TrajectoryRaster
from gpocc_env.scenes import SceneLoadError, load_scene_file
from gpocc_env.scenes.scene import ScenePart, SemanticScene
from gpocc_env.voxels.rasterize import surface_voxels
from gpocc_env.voxels.scene_grid import scene_grid_spec
from gpocc_env.voxels.trace import RayCastConfig
from tests.gpocc_env.agent.fake_scenes import box_room
from tests.gpocc_env.scenes.test_loaders import _scan_like, _write_ply

# --- sizes --------------------------------------------------------------------------------------


def test_a_stray_vertex_is_refused_at_load_naming_the_file_and_the_cause(tmp_path):
    v, f, labels = _scan_like()
    v[6] = [20_000.0, 0.5, 0.45]  # one chair corner 20 km away
    labels = [2 if lab == 99 else lab for lab in labels]  # no unmapped-label warning here
    _write_ply(tmp_path / "scan.ply", v, f, labels)
    with pytest.raises(
        SceneLoadError, match=r"scan\.ply: a scene 2e\+04 m across .*not an indoor scene: a stray vertex, or"
    ):
        load_scene_file(tmp_path / "scan.ply")
    with pytest.raises(ValueError, match=r"extent 20000 m.*farthest parts: 'wall_w'.*'far' \(x = 20000\)"):
        SemanticScene(
            [
                *box_room().parts,
                ScenePart(
                    trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [20_000, 1, 0]], [[0, 1, 2]]),
                    11,
                    9,
                    "shell",
                    "far",
                ),
            ],
            [np.array([[0, 0], [1, 0], [1, 1]])],
        )


def test_grids_rasters_and_triangles_past_their_limits_are_refused_before_allocating():
    with pytest.raises(ValueError, match=r"scene grid: .* voxels .*GiB.*voxel_size 0\.0001 m is too small"):
        VoxelGridSpec.around_bounds(np.array([[0, 0, 0], [10, 10, 3]]), voxel_size=1e-4)
    with pytest.raises(ValueError, match="NaN or inf"):
        VoxelGridSpec.around_bounds(np.array([[0, 0, 0], [np.nan, 1, 1]]))
    room = box_room()
    grid = scene_grid_spec(room)
    with pytest.raises(ValueError, match=r"explored-area raster.*coverage_cell_m=0\.0001 m is too small"):
        CoverageTracker(room, grid, 1e-4, 1.5)
    with pytest.raises(ValueError, match=r"collision raster.*collision_cell=0\.0001 m is too small"):
        obstacle_raster(room, AgentConfig(collision_cell=1e-4))
    with pytest.raises(ValueError, match=r"trajectory raster.*map_cell_m=0\.0001 m is too small"):
        TrajectoryRaster(np.zeros(2), (50_000, 40_000), 1e-4)
    far = np.array([[0.0, 0.0, 0.1], [1.0, 0.0, 0.1], [2_000.0, 1.0, 0.1]])
    with pytest.raises(ValueError, match=r"triangle edge of 2000 m .* a stray vertex\? check units"):
        surface_voxels(far, np.array([[0, 1, 2]]), grid)


def test_a_large_triangle_is_voxelized_in_bounded_chunks_with_the_same_result():
    grid = VoxelGridSpec(np.zeros(3), 0.1, (40, 30, 10))
    tri = np.array([[0.05, 0.02, 0.31], [3.9, 0.4, 0.52], [1.3, 2.95, 0.47]])
    whole = surface_voxels(tri, np.array([[0, 1, 2]]), grid)
    chunked = surface_voxels(tri, np.array([[0, 1, 2]]), grid, max_candidates_per_chunk=27 * 50)
    assert len(whole) > 300
    np.testing.assert_array_equal(whole, chunked)


def test_camera_sizes_past_the_limit_are_config_errors():
    with pytest.raises(ValueError, match=r"CameraConfig\.width=100000 exceeds the limit of 4096 pixels"):
        gym.make("GPOcc/Explore-v0", camera={"width": 100_000})


# --- values -------------------------------------------------------------------------------------


def test_nan_vertices_are_refused_at_load_naming_the_file_and_the_vertex(tmp_path):
    v, f, labels = _scan_like()
    v[5, 1] = np.nan
    _write_ply(tmp_path / "scan.ply", v, f, labels)
    with pytest.raises(
        SceneLoadError, match=r"scan\.ply: 1 of its 16 vertices hold NaN or inf, .*vertex 5 = \[1\.0, nan"
    ):
        load_scene_file(tmp_path / "scan.ply")
    mesh = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, np.inf, 0]], [[0, 1, 2]], process=False)
    with pytest.raises(ValueError, match=r"ScenePart 'rug': 1 of its 3 vertices hold NaN or inf"):
        ScenePart(mesh, 11, 1, "shell", "rug")


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: CameraConfig(width=True), "CameraConfig.width"),
        (lambda: CameraConfig(num_cameras=True), "CameraConfig.num_cameras"),
        (lambda: ObservationConfig(map_size=True), "ObservationConfig.map_size"),
        (lambda: ExploreConfig(scene_pool=True), "ExploreConfig.scene_pool"),
        (lambda: RayCastConfig(pixel_stride=True), "RayCastConfig.pixel_stride"),
    ],
)
def test_bools_are_not_ints(make, field):
    with pytest.raises(ValueError, match=rf"{field} must be .*int.*got True"):
        make()


def test_a_bad_scene_fails_when_the_env_is_made():
    for spec, match in (
        ("no_such_scene", "cannot make a scene of 'no_such_scene'"),
        ("train:100000", "past the end of the train split"),
    ):
        with pytest.raises(ValueError, match=rf"unknown scene .*{match}"):
            gym.make("GPOcc/Explore-v0", scene=spec)
    with pytest.raises(SceneLoadError, match=r"/nowhere/room\.glb: file not found") as err:
        gym.make("GPOcc/Explore-v0", scene="/nowhere/room.glb")  # keeps its class through the env
    assert err.value.reason == "missing"
    with pytest.raises(ValueError, match=r"SceneLoadOptions\.from_dict: unknown keys \['up'\]"):
        gym.make("GPOcc/Explore-v0", scene="studio", scene_options={"up": "z"})
