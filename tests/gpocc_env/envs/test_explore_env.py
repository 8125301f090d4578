"""Behaviour of ExploreEnv: determinism, walls, coverage, rewards, observations, rendering, errors."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from gpocc_env.envs.explore import ExploreEnv
from tests.gpocc_env.agent.fake_scenes import box_room
from tests.gpocc_env.envs.conftest import small_kwargs


def _coverage(env):
    """The coverage of ``env``'s episode so far (its trace through its floor raster)."""
    world = env.episode.world
    return world.coverage.stats(world.trace)


def _random_walk(env, n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        # Mostly forward, so that the walk reaches walls and the divider.
        a = 0 if rng.random() < 0.6 else int(rng.integers(1, 3))
        yield a, env.step(a)


def test_seeded_determinism_50_steps():
    envs = [gym.make("GPOcc/Explore-v0", **small_kwargs()) for _ in range(2)]
    obs = [e.reset(seed=123)[0] for e in envs]
    for k in obs[0]:
        assert np.array_equal(obs[0][k], obs[1][k]), k
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = int(rng.integers(3))
        outs = [e.step(a) for e in envs]
        for k in outs[0][0]:
            assert np.array_equal(outs[0][0][k], outs[1][0][k]), k
        assert outs[0][1] == outs[1][1]
    other = gym.make("GPOcc/Explore-v0", **small_kwargs())
    o3, _ = other.reset(seed=124)
    assert not np.array_equal(o3["rgb"], obs[0]["rgb"])  # another seed, another start
    for e in [*envs, other]:
        e.close()


def test_agent_cannot_pass_through_walls():
    env = ExploreEnv(**small_kwargs())
    env.reset(seed=3)
    nav = env.navigation
    prev = env.agent_pose
    collided_once = False
    for _, (_, _, _, _, info) in _random_walk(env, 150, seed=1):
        pose = env.agent_pose
        assert nav.is_free(pose.xy)
        assert 0.18 - 1e-6 <= pose.x <= 5.0 - 0.18 + 1e-6 and 0.18 - 1e-6 <= pose.y <= 4.0 - 0.18 + 1e-6
        if (prev.x - 2.5) * (pose.x - 2.5) < 0:  # crossed the divider plane: only above its end (y > 2.4)
            assert min(prev.y, pose.y) > 2.4
        collided_once |= info["collided"]
        prev = pose
    assert collided_once and env.unwrapped.episode.collisions > 0
    env.close()


def test_coverage_monotone_and_reward_terms_sum():
    env = ExploreEnv(
        **small_kwargs(reward={"coverage": 0.02, "occupancy": 1.0, "collision": 0.05, "step": 0.01})
    )
    _, info = env.reset(seed=0)
    area, vol = info["explored_area_m2"], info["observed_volume_m3"]
    total_cov = 0.0
    for _, (obs, reward, term, trunc, info) in _random_walk(env, 60, seed=2):
        assert info["explored_area_m2"] >= area - 1e-12 and info["observed_volume_m3"] >= vol - 1e-12
        assert set(info["reward_terms"]) == {"coverage", "occupancy", "collision", "step"}
        assert reward == pytest.approx(sum(info["reward_terms"].values()), abs=1e-12)
        assert info["reward_terms"]["collision"] == (-0.05 if info["collided"] else 0.0)
        assert 0.0 <= obs["coverage"][0] <= 1.0 and obs["coverage"][0] == pytest.approx(
            info["explored_ratio"]
        )
        total_cov += info["reward_terms"]["coverage"]
        area, vol = info["explored_area_m2"], info["observed_volume_m3"]
        assert not term and not trunc
    assert area > 1.0
    assert total_cov == pytest.approx(0.02 * (area - env.reset(seed=0)[1]["explored_area_m2"]), rel=1e-9)
    env.close()


def test_embodied_reward_is_the_gain_of_the_evaluated_iou():
    env = ExploreEnv(**small_kwargs(reward={"coverage": 0.0, "embodied": 10.0}, info_metrics=True))
    _, info = env.reset(seed=0)
    start = prev = info["iou"]
    total = 0.0
    for _, (_, reward, _, _, info) in _random_walk(env, 30, seed=5):
        # The term reads the same IoU on the observed voxels that the evaluation reports.
        assert reward == pytest.approx(10.0 * (info["iou"] - prev), abs=1e-9)
        total, prev = total + reward, info["iou"]
    assert total == pytest.approx(10.0 * (info["iou"] - start), abs=1e-9)
    assert (
        abs(total) > 1e-6
    )  # the oracle's IoU moves too (it is scored on the env's trace), so this is not 0 = 0
    env.close()
    with pytest.raises(ValueError, match=r"embodied rewards .* need a mapper"):
        ExploreEnv(**small_kwargs(mapper=None, reward={"embodied": 1.0}))


def test_oracle_iou_and_metrics():
    env = ExploreEnv(**small_kwargs(info_metrics=True))
    env.reset(seed=0)
    info = [step[4] for _, step in _random_walk(env, 40, seed=4)][-1]
    # The oracle sees exact depth and labels: on what it observed it is almost perfect.
    assert info["iou"] > 0.95 and info["miou"] > 0.8
    assert 0.0 < info["scene_iou"] < info["iou"]
    env.close()


def test_ground_truth_label_oracle_skips_label_pass():
    env = ExploreEnv(**small_kwargs(info_metrics=True, mapper_kwargs={"label_source": "ground_truth"}))
    env.reset(seed=0)
    info = [step[4] for _, step in _random_walk(env, 20, seed=4)][-1]
    assert env.episode.frames[0].labels is None  # RGB and depth only
    assert info["iou"] > 0.95
    env.close()


def test_observations_match_space_and_frames():
    env = ExploreEnv(
        **small_kwargs(observation={"keys": ("rgb", "depth", "pose", "map", "occupancy", "coverage")})
    )
    obs, _ = env.reset(seed=0, options={"start_pose": (1.0, 1.0, 0.0)})
    assert env.observation_space.contains(obs)
    assert np.allclose(obs["pose"], 0.0)
    obs, *_ = env.step(0)  # forward 0.25 m along the start heading
    assert obs["pose"][0] == pytest.approx(0.25, abs=1e-6) and obs["pose"][1] == pytest.approx(0.0, abs=1e-6)
    obs, *_ = env.step(1)
    assert obs["pose"][2] == pytest.approx(math.radians(30), abs=1e-6)
    m = obs["map"].transpose(2, 0, 1)
    assert obs["map"].shape == (64, 64, 3) and set(np.unique(m)) <= {0, 255}
    assert m[2, 31:33, 31:33].max() == 255  # the trajectory passes under the agent at the map centre
    assert m[0].any() and m[1].any()  # walls and free space seen
    assert obs["occupancy"].shape == (60, 60, 36) and obs["occupancy"].max() <= 11
    assert obs["depth"].dtype == np.float32 and obs["depth"].max() > 0
    env.close()


def test_windowed_map_matches_full_projection():
    from gpocc_env.envs.topdown import obstacle_and_explored
    from gpocc_env.mappers import occupancy_labels

    env = ExploreEnv(**small_kwargs(observation={"map_size": 32, "map_cell_m": 0.1}))
    env.reset(seed=1)
    for _, (obs, *_rest) in _random_walk(env, 15, seed=6):
        grid = env.ground_truth.grid
        occ, exp = obstacle_and_explored(
            occupancy_labels(env.mapper), env.mapper.observed(), env.episode.world.band
        )
        ref = env._map_sampler.sample([occ, exp], grid.origin[:2], grid.voxel_size, env.agent_pose)
        assert np.array_equal(obs["map"][..., :2].transpose(2, 0, 1), ref)
    env.close()


def test_channel_first_layout():
    keys = ("rgb", "depth", "pose", "map", "coverage")
    env = ExploreEnv(**small_kwargs(observation={"image_layout": "chw", "keys": keys}))
    obs, _ = env.reset(seed=0)
    assert (
        obs["rgb"].shape == (3, 64, 64)
        and obs["depth"].shape == (1, 64, 64)
        and obs["map"].shape == (3, 64, 64)
    )
    assert env.observation_space.contains(obs)
    hwc = ExploreEnv(**small_kwargs())
    ref, _ = hwc.reset(seed=0)
    assert np.array_equal(obs["rgb"], ref["rgb"].transpose(2, 0, 1))
    assert np.array_equal(obs["map"], ref["map"].transpose(2, 0, 1))
    env.close()
    hwc.close()


def test_multiview_rig_and_continuous():
    env = gym.make("GPOcc/ExploreMultiView-v0", **small_kwargs())
    obs, _ = env.reset(seed=0)
    assert {f"rgb_{i}" for i in range(4)} <= set(obs) and "rgb" not in obs
    assert not np.array_equal(obs["rgb_0"], obs["rgb_2"])  # front and back cameras differ
    single = ExploreEnv(**small_kwargs())
    single.reset(seed=0)
    # Four cameras observe at least as much as one at the same pose.
    assert _coverage(env.unwrapped).observed_m3 > _coverage(single).observed_m3
    env.close()
    single.close()
    cont = gym.make("GPOcc/ExploreContinuous-v0", **small_kwargs())
    cont.reset(seed=0)
    obs, *_ = cont.step(np.array([1.0, 0.5], dtype=np.float32))
    assert obs["pose"][2] == pytest.approx(math.radians(15), abs=1e-5)
    cont.close()


def test_render_composite_and_stop():
    env = ExploreEnv(render_mode="rgb_array", **small_kwargs(motion={"stop_action": True}))
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (256, 768, 3) and img.dtype == np.uint8
    assert len(np.unique(img[:, 512:].reshape(-1, 3), axis=0)) > 3  # the ground-truth map has classes
    _, _, terminated, truncated, _ = env.step(env.action_names.index("stop"))
    assert terminated and not truncated
    env.close()


def test_coverage_target_terminates():
    env = ExploreEnv(**small_kwargs(coverage_target=0.02))
    env.reset(seed=0)
    terms = [step[2] for _, step in _random_walk(env, 40, seed=5)]
    assert any(terms)
    env.close()


def test_bad_inputs_give_clear_errors():
    with pytest.raises(ValueError, match=r"unknown or repeated key.*valid keys are"):
        ExploreEnv(**small_kwargs(observation={"keys": ("rgb", "lidar")}))
    with pytest.raises(ValueError, match=r"unknown keys \['camra'\]"):
        ExploreEnv(camra={"width": 64})
    with pytest.raises(ValueError, match="need a mapper"):
        ExploreEnv(**small_kwargs(mapper=None, observation={"keys": ("rgb", "map")}))
    env = ExploreEnv(**small_kwargs())
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    with pytest.raises(ValueError, match="unknown scene 'no-such-scene'"):
        env.reset(seed=0, options={"scene": "no-such-scene"})
    with pytest.raises(ValueError, match="not navigable"):
        env.reset(seed=0, options={"start_pose": (2.5, 1.0, 0.0)})  # inside the divider
    with pytest.raises(ValueError, match="start_pose must be"):
        env.reset(seed=0, options={"start_pose": (1.0, 1.0)})
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['scen'\]"):
        env.reset(seed=0, options={"scen": "x"})
    env.reset(seed=0)
    for bad in (3, -1, 1.5, "forward", np.array([0, 1])):
        with pytest.raises(ValueError, match="invalid action"):
            env.step(bad)
    env.close()
    cont = ExploreEnv(**small_kwargs(motion={"mode": "continuous"}))
    cont.reset(seed=0)
    with pytest.raises(ValueError, match="invalid action"):
        cont.step(np.array([2.0, 0.0]))
    cont.close()


def test_no_mapper_mode():
    env = ExploreEnv(**small_kwargs(mapper=None))
    obs, info = env.reset(seed=0)
    assert "map" not in obs and info["observed_volume_m3"] > 0
    env.step(0)
    env.close()


@pytest.mark.parametrize("label_source", ["image", "ground_truth"])
def test_gl_trace_backend_matches_the_numpy_backend(label_source):
    kw = {"info_metrics": True, "mapper_kwargs": {"label_source": label_source}}
    envs = {b: ExploreEnv(**small_kwargs(trace_backend=b, **kw)) for b in ("gl", "numpy")}
    runs = {}
    for backend, env in envs.items():
        env.reset(seed=3)
        runs[backend] = [step for _, step in _random_walk(env, 25, seed=5)]
    # One trace per env, shared by coverage and the oracle: on the GL side, or the numpy twin.
    assert envs["gl"].episode.world.trace.draw_trace is not None
    assert envs["numpy"].episode.world.trace.draw_trace is None
    assert all(env.mapper.traced and env.mapper.trace is env.episode.world.trace for env in envs.values())
    for (obs_g, rew_g, *_, info_g), (obs_n, rew_n, *_, info_n) in zip(runs["gl"], runs["numpy"], strict=True):
        assert info_g["explored_ratio"] == pytest.approx(info_n["explored_ratio"], abs=2e-3)
        assert info_g["observed_volume_m3"] == pytest.approx(info_n["observed_volume_m3"], rel=1e-3)
        assert rew_g == pytest.approx(rew_n, abs=2e-3)
        assert (obs_g["map"] == obs_n["map"]).mean() > 0.995
        assert info_g["iou"] == pytest.approx(info_n["iou"], abs=5e-3)
    for env in envs.values():
        env.close()


def test_gl_trace_is_released_with_the_scene():
    env = ExploreEnv(**small_kwargs())
    env.reset(seed=0)
    trace = env.episode.world.trace
    assert trace.draw_trace is trace and env.mapper.trace is trace and env.episode.world.mapper_shares_trace
    env.close()
    assert env.episode is None and env.mapper.trace is None and trace._buffers == {}


def test_a_closed_env_leaves_no_scene_alive_in_module_caches():
    import gc
    import weakref

    from gpocc_env.agent import collision
    from gpocc_env.envs import scene_source

    scene = box_room(size=(5.0, 4.0), divider=True)
    ref, key = weakref.ref(scene), id(scene)
    env = ExploreEnv(**small_kwargs(scene=scene))
    del scene
    env.reset(seed=0)
    env.step(0)
    assert key in scene_source._GT_CACHE and any(k[0] == key for k in collision._CACHE)
    env.close()
    del env
    gc.collect()
    # The ground-truth and navigation caches held the last 16 scenes of the process (with their
    # meshes and rasters) after their envs were gone: RSS grew with every new scene or env.
    assert ref() is None
    assert key not in scene_source._GT_CACHE and not any(k[0] == key for k in collision._CACHE)
