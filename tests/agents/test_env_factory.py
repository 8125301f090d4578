from __future__ import annotations

import pytest

from agents.env_factory import EnvSpec, ScenePoolSpec, worker_indices


@pytest.mark.parametrize(
    ("preset", "coverage", "occupancy", "embodied"),
    [
        ("coverage", 1.0, 0.0, 0.0),
        ("occupancy", 0.0, 20.0, 0.0),
        ("both", 1.0, 20.0, 0.0),
        ("embodied", 1.0, 0.0, 100.0),
        ("all", 1.0, 20.0, 100.0),
    ],
)
def test_reward_presets_turn_into_env_reward_weights(preset, coverage, occupancy, embodied):
    reward = EnvSpec(reward=preset).make_kwargs()["reward"]
    assert (reward["coverage"], reward["occupancy"], reward["embodied"]) == (coverage, occupancy, embodied)


def test_env_spec_checks_and_round_trip():
    with pytest.raises(ValueError, match="reward"):
        EnvSpec(reward="speed")
    with pytest.raises(ValueError, match="mapper_checkpoint"):
        EnvSpec(mapper="gpocc")
    with pytest.raises(ValueError, match="unknown key"):
        EnvSpec.from_dict({"image": 32})
    spec = EnvSpec(image_size=32, observation_keys=["depth", "pose"])
    assert EnvSpec.from_dict(spec.to_dict()) == spec
    kwargs = spec.make_kwargs()
    assert kwargs["camera"] == {"width": 32, "height": 32} and kwargs["observation"]["keys"] == (
        "depth",
        "pose",
    )


def test_workers_get_disjoint_scene_shares():
    pool = ScenePoolSpec(split="train", count=5)
    shares = [worker_indices(pool, r, 2) for r in range(2)]
    assert shares == [[0, 2, 4], [1, 3]]
    assert worker_indices(ScenePoolSpec(count=1), 1, 2) == [0]


def test_gpocc_mapper_sees_frames_at_its_training_size():
    spec = EnvSpec(image_size=64, mapper="gpocc", mapper_checkpoint="model.pt")
    assert spec.make_kwargs()["mapper_kwargs"] == {"checkpoint": "model.pt", "image_size": (128, 128)}
    same = EnvSpec(image_size=128, mapper="gpocc", mapper_checkpoint="model.pt")
    assert same.make_kwargs()["mapper_kwargs"] == {"checkpoint": "model.pt"}
    scheduled = same.replace(mapper_keyframe_every=4)
    assert scheduled.make_kwargs()["mapper_kwargs"] == {"checkpoint": "model.pt", "keyframe_every": 4}
    with pytest.raises(ValueError, match="mapper_keyframe_every applies to mapper='gpocc' only"):
        EnvSpec(mapper_keyframe_every=4)
    with pytest.raises(ValueError, match="mapper_keyframe_every must be an int >= 0"):
        same.replace(mapper_keyframe_every=-1)


def test_a_subprocess_worker_runs_torch_on_one_thread(monkeypatch):
    """Workers share the cores: torch's spin-waiting threads would slow the learned mapper's step."""
    import torch

    from agents.env_factory import worker_env_builder

    calls: list[int] = []
    monkeypatch.setattr(torch, "set_num_threads", calls.append)
    spec, pool = EnvSpec(max_episode_steps=5), ScenePoolSpec(count=1)
    for one_thread, expected in ((False, []), (True, [1])):
        calls.clear()
        env = worker_env_builder(spec, pool, 0, 2, None, one_thread=one_thread)()
        assert calls == expected
        assert env.observation_space["rgb"].shape == (3, 64, 64)  # channels first, as SB3 wants
        env.close()


def test_subprocess_workers_start_with_one_thread_per_math_library(monkeypatch):
    """The workers' NumPy (OpenBLAS), OpenMP and MKL pools are sized when they load, in the worker."""
    import os

    from stable_baselines3.common import vec_env

    from agents.env_factory import make_vec_env
    from gpocc_env.core.threads import WORKER_THREAD_VARS

    seen: list[dict[str, str | None]] = []

    class RecordingSubprocVecEnv:
        def __init__(self, fns):
            seen.append({name: os.environ.get(name) for name in WORKER_THREAD_VARS})
            self.n_envs = len(fns)

        def seed(self, seed):
            return None

    monkeypatch.setattr(vec_env, "SubprocVecEnv", RecordingSubprocVecEnv)
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")  # a caller's own choice is kept
    venv = make_vec_env(EnvSpec(max_episode_steps=5), ScenePoolSpec(count=2), 2, seed=0)
    assert venv.n_envs == 2
    assert seen == [{"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "3", "MKL_NUM_THREADS": "1"}]
    assert "OPENBLAS_NUM_THREADS" not in os.environ and os.environ["OMP_NUM_THREADS"] == "3"  # restored
