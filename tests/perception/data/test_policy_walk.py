"""Active data: a data set from the walks of a trained policy (``walk="policy"``), next to the scripted one.

One tiny PPO policy is trained for 32 steps (module fixture, ~10 s); each build is one or two
sequences of 4 frames at 32 x 32.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from agents.env_factory import EnvSpec, ScenePoolSpec
from agents.sb3.config import PolicyTrainConfig
from agents.sb3.policy_agent import PolicyAgent
from agents.sb3.train import train_policy
from gpocc_env.agent import AgentConfig, MotionConfig, navigation_grid
from perception.data import (
    DatasetConfig,
    DatasetError,
    FrameDataset,
    SequenceDataset,
    build_dataset,
    load_config,
    read_manifest,
    verify_shards,
)
from perception.data.cli import main as data_main
from perception.data.policy_walk import policy_walk
from perception.data.randomize import DomainRandomization
from perception.data.sequence import SEQUENCE_KEYS, _split_scene, build_sequence
from perception.data.shards import read_sequence, shard_name
from perception.data.walk import WalkConfig, scripted_walk


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    """The ``policy.pt`` of a PPO run trained for 32 steps on 32 px images (oracle map, default keys)."""
    out = tmp_path_factory.mktemp("ppo") / "run"
    config = PolicyTrainConfig(
        total_timesteps=32,
        env=EnvSpec(image_size=32, max_episode_steps=16),
        train_scenes=ScenePoolSpec(split="val", count=1, first=1),
        eval_scenes=ScenePoolSpec(split="val", count=1, first=1),
        n_envs=1,
        vec_env="dummy",
        eval_freq=0,
        checkpoint_freq=0,
        tensorboard=False,
        output_dir=str(out),
        algo_kwargs={"n_steps": 32, "batch_size": 16, "n_epochs": 1},
    )
    return str(train_policy(config).policy_path)


def _config(out_dir, **changes) -> DatasetConfig:
    base = dict(split="val", num_scenes=1, out_dir=str(out_dir), frames_per_sequence=4, image_size=32, seed=5)
    base.update(changes)
    return DatasetConfig(**base)


def _poses(config: DatasetConfig, sequence: int = 0) -> np.ndarray:
    path = config.out_path / shard_name(sequence // config.sequences_per_shard)
    return read_sequence(path, sequence, ("cam_to_world",))["cam_to_world"]


def _run_dir(policy: str) -> Path:
    return Path(policy).parent


def _shas(root) -> list[str]:
    return [e["sha256"] for e in read_manifest(root)["shards"]]


def test_a_policy_data_set_loads_like_a_scripted_one_and_holds_other_walks(policy, tmp_path):
    active = _config(tmp_path / "active", walk="policy", policy=policy)
    scripted = _config(tmp_path / "scripted")
    build_dataset(active, progress=False)
    build_dataset(scripted, progress=False)
    manifest = read_manifest(active.out_path)
    verify_shards(active.out_path, manifest)
    assert (
        manifest["config"]["walk"] == "policy" and manifest["config"]["policy_sha256"] == active.policy_sha256
    )
    assert "walk" not in read_manifest(scripted.out_path)["config"]  # a scripted manifest as before

    # The same keys, dtypes and shapes as a scripted build: every reader takes it.
    a = read_sequence(active.out_path / shard_name(0), 0)
    b = read_sequence(scripted.out_path / shard_name(0), 0)
    assert list(a) == list(b) == list(SEQUENCE_KEYS)
    for key in a:
        assert a[key].dtype == b[key].dtype and a[key].shape == b[key].shape, key
    frame = FrameDataset(active.out_path)[1]
    assert frame["images"].shape == (1, 3, 32, 32) and frame["local_labels"].shape == (1, 60, 60, 36)
    assert SequenceDataset(active.out_path)[0]["observed"].shape[0] == 4

    # The same start (the shared start pose), then another walk.
    np.testing.assert_array_equal(a["cam_to_world"][0], b["cam_to_world"][0])
    assert not np.allclose(a["cam_to_world"][1:], b["cam_to_world"][1:])


def test_policy_walk_keeps_the_scripted_walks_camera_convention(policy):
    """Poses every frames_between env steps, at the data set's height and pitch (not the env's level camera)."""
    scene = _split_scene("val", 0)
    walk = WalkConfig(num_frames=5, frames_between=2, pitch_rad=math.radians(-15.0), camera_height=1.2)
    poses = policy_walk(scene, np.random.default_rng([5, 0]), walk, policy)
    assert poses.shape == (5, 4, 4) and poses.dtype == np.float64
    reference = scripted_walk(scene, np.random.default_rng([5, 0]), walk)
    np.testing.assert_array_equal(poses[0], reference[0])  # same start pose, same convention
    np.testing.assert_allclose(poses[:, :3, 3][:, 2], scene.floor_z + 1.2, atol=1e-9)
    # OpenCV camera: the optical axis (+z column) is pitched by the data set's pitch.
    np.testing.assert_allclose(poses[:, 2, 2], math.sin(math.radians(-15.0)), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(poses[:, :3, :3]), 1.0, atol=1e-9)
    # The env's motion between two kept poses: at most 2 steps of 0.25 m, turns of 30 deg multiples.
    motion = MotionConfig()
    step = np.linalg.norm(np.diff(poses[:, :2, 3], axis=0), axis=1)
    assert np.all(step <= walk.frames_between * motion.forward_m + 1e-6)
    yaw = np.arctan2(poses[:, 1, 2], poses[:, 0, 2])
    turns = np.degrees(np.diff(yaw)) / motion.turn_deg
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-6)
    nav = navigation_grid(scene, AgentConfig())
    assert all(nav.is_free(p[:2, 3]) for p in poses)
    # Deterministic actions are the policy's most likely ones (what PolicyAgent.act picks).
    agent = PolicyAgent.load(policy)
    obs = {k: s.sample() for k, s in agent.space.items()}
    probs = agent.action_probabilities(obs)
    assert probs.shape == (3,) and probs.sum() == pytest.approx(1.0, abs=1e-6)
    assert agent.act(obs, {}) == int(np.argmax(probs))
    det = policy_walk(scene, np.random.default_rng([5, 0]), walk, policy, actions="deterministic")
    np.testing.assert_array_equal(det[0], poses[0])


def test_a_randomised_policy_sequence_has_the_scripted_ones_draws(policy):
    """Domain randomisation draws from its own stream: the scene, camera and start do not depend on the walk."""
    r = DomainRandomization(hfov_deg=(70.0, 80.0))
    active = build_sequence(_config("unused", randomize=r, walk="policy", policy=policy), 0)
    scripted = build_sequence(_config("unused", randomize=r), 0)
    for key in ("scene_labels", "scene_grid_to_world", "intrinsics"):
        np.testing.assert_array_equal(active[key], scripted[key], err_msg=key)
    np.testing.assert_array_equal(active["cam_to_world"][0], scripted["cam_to_world"][0])
    assert not np.allclose(active["cam_to_world"], scripted["cam_to_world"])


def test_policy_builds_are_byte_identical_and_the_cli_takes_walk_and_policy(policy, tmp_path):
    threads = torch.get_num_threads()
    first = _config(tmp_path / "first", walk="policy", policy=policy)
    build_dataset(first, progress=False)
    assert torch.get_num_threads() == threads  # the walk's one thread is given back
    out = tmp_path / "cli"
    argv = ["--split", "val", "--num-scenes", "1", "--out-dir", str(out), "--frames-per-sequence", "4"]
    argv += ["--image-size", "32", "--seed", "5", "--walk", "policy", "--policy", policy, "--no-progress"]
    assert data_main(argv) == 0
    assert _shas(out) == _shas(first.out_path)
    assert load_config(out) == first.replace(out_dir=str(out))


def test_a_resumed_build_with_another_policy_is_refused(policy, tmp_path):
    root = tmp_path / "ds"
    config = _config(root, walk="policy", policy=policy)
    build_dataset(config, progress=False)
    # Another policy file (a copy of the run with one weight changed): another config.
    run = tmp_path / "run2"
    shutil.copytree(_run_dir(policy), run)
    payload = torch.load(run / "policy.pt", weights_only=True)
    name = next(iter(payload["state_dict"]))
    payload["state_dict"][name] = payload["state_dict"][name] + 0.5
    torch.save(payload, run / "policy.pt")
    other = _config(root, walk="policy", policy=str(run / "policy.pt"))
    with pytest.raises(DatasetError, match="another config"):
        build_dataset(other, resume=True, progress=False)
    with pytest.raises(DatasetError, match="another config"):
        build_dataset(_config(root), resume=True, progress=False)  # the scripted walk
    # The manifest's policy path holding other bytes than at the build (a policy saved over it):
    # its sha256 no longer matches.
    moved = tmp_path / "moved"
    shutil.copytree(root, moved)
    manifest = json.loads((moved / "manifest.json").read_text())
    manifest["config"]["policy"] = str(run / "policy.pt")
    (moved / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match=r"policy_sha256.*changed since"):
        load_config(moved)
    # The same policy resumes: every shard is kept.
    mtime = (root / shard_name(0)).stat().st_mtime_ns
    build_dataset(config, resume=True, progress=False)
    assert (root / shard_name(0)).stat().st_mtime_ns == mtime


def test_walk_config_errors_name_the_field_and_the_fix(policy, tmp_path, capsys):
    run = _run_dir(policy)
    with pytest.raises(ValueError, match=r"walk='policy' needs policy.*--policy PATH"):
        _config(tmp_path, walk="policy")
    with pytest.raises(
        ValueError, match=r"DatasetConfig.policy is set but walk is 'scripted'.*--walk policy"
    ):
        _config(tmp_path, policy=policy)
    with pytest.raises(ValueError, match=r"DatasetConfig.policy_actions is set but walk is 'scripted'"):
        _config(tmp_path, policy_actions="deterministic")
    with pytest.raises(ValueError, match=r"DatasetConfig.walk must be one of"):
        _config(tmp_path, walk="frontier")
    with pytest.raises(ValueError, match=r"DatasetConfig.policy_actions must be one of"):
        _config(tmp_path, walk="policy", policy=policy, policy_actions="greedy")
    with pytest.raises(FileNotFoundError, match=r"DatasetConfig.policy: no file at .*nope.pt"):
        _config(tmp_path, walk="policy", policy=str(tmp_path / "nope.pt"))
    with pytest.raises(ValueError, match=r"DatasetConfig.policy: .*SB3 zip.*policy.pt"):
        _config(tmp_path, walk="policy", policy=str(run / "model.zip"))
    lonely = tmp_path / "lonely"
    lonely.mkdir()
    shutil.copy(policy, lonely / "policy.pt")
    with pytest.raises(FileNotFoundError, match=r"no policy.json beside"):
        _config(tmp_path, walk="policy", policy=str(lonely / "policy.pt"))
    shutil.copy(run / "policy.json", lonely / "policy.json")
    with pytest.raises(FileNotFoundError, match=r"no train_config.json in"):
        _config(tmp_path, walk="policy", policy=str(lonely / "policy.pt"))
    spec = json.loads((run / "train_config.json").read_text())
    spec["env"].update(mapper="gpocc", mapper_checkpoint=str(tmp_path / "gone.pt"))
    (lonely / "train_config.json").write_text(json.dumps(spec))
    with pytest.raises(FileNotFoundError, match=r"reads the mapper checkpoint .*gone.pt.*, not found"):
        _config(tmp_path, walk="policy", policy=str(lonely / "policy.pt"))
    with pytest.raises(ValueError, match=r"DatasetConfig.policy_sha256: .* changed since"):
        _config(tmp_path, walk="policy", policy=policy, policy_sha256="0" * 64)
    # The CLI: one line naming the field.
    argv = ["--split", "val", "--num-scenes", "1", "--out-dir", str(tmp_path / "x"), "--walk", "policy"]
    assert data_main(argv) == 2
    err = capsys.readouterr().err
    assert "DatasetConfig.walk='policy' needs policy" in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow  # spawns 2 build workers, each importing torch, SB3 and the env (~1 min on a busy machine)
def test_policy_shards_do_not_depend_on_worker_count(policy, tmp_path):
    one = _config(tmp_path / "one", num_scenes=2, sequences_per_shard=1, walk="policy", policy=policy)
    build_dataset(one, progress=False)
    two = one.replace(out_dir=str(tmp_path / "two"), workers=2)
    build_dataset(two, progress=False)
    assert _shas(two.out_path) == _shas(one.out_path)
