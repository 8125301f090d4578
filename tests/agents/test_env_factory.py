from __future__ import annotations

import pytest

from agents.env_factory import EnvSpec, ScenePoolSpec, worker_indices


@pytest.mark.parametrize(
    ("preset", "coverage", "occupancy"),
    [("coverage", 1.0, 0.0), ("occupancy", 0.0, 20.0), ("both", 1.0, 20.0)],
)
def test_reward_presets_turn_into_env_reward_weights(preset, coverage, occupancy):
    kwargs = EnvSpec(reward=preset).make_kwargs()
    assert kwargs["reward"]["coverage"] == coverage and kwargs["reward"]["occupancy"] == occupancy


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
