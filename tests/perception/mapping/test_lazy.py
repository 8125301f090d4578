"""The learned mapper the env builds reads its checkpoint at first use, so forked vector envs do not hang."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

from gpocc_env.mappers.registry import make_mapper
from perception.checkpoints import save_checkpoint
from perception.mapping import GPOccMapper
from perception.mapping.lazy import ENV_KEYFRAMES, LazyGPOccMapper
from perception.models import GPOccModel, preset
from tests.perception.mapping.rig import SCENE, SMALL, make_frames

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> str:
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("lazy") / "m.pt"
    return str(save_checkpoint(path, GPOccModel(preset("gpocc", **SMALL))))


def test_the_checkpoint_is_read_at_first_use_and_gives_the_eager_mapper(checkpoint):
    lazy = make_mapper("gpocc", checkpoint=checkpoint, image_size=(32, 32))
    assert isinstance(lazy, LazyGPOccMapper) and isinstance(lazy, GPOccMapper) and not lazy.built
    assert lazy.needs_labels is False and not lazy.built  # a class attribute needs no model
    lazy.close()  # closing an unused mapper reads nothing
    assert not lazy.built
    eager = GPOccMapper.from_checkpoint(checkpoint, image_size=(32, 32), **ENV_KEYFRAMES)
    for mapper in (lazy, eager):
        mapper.reset(SCENE)
        mapper.update(make_frames(0))
    assert lazy.built and lazy.config == eager.config
    np.testing.assert_array_equal(lazy.observed(), eager.observed())
    np.testing.assert_allclose(lazy.occupancy(), eager.occupancy(), atol=1e-6)


def test_the_envs_mapper_integrates_keyframes_unless_told_otherwise(checkpoint):
    default = make_mapper("gpocc", checkpoint=checkpoint)
    assert default.config.keyframe_translation == ENV_KEYFRAMES["keyframe_translation"] > 0
    assert default.config.keyframe_rotation_deg == ENV_KEYFRAMES["keyframe_rotation_deg"] > 0
    every = make_mapper("gpocc", checkpoint=checkpoint, keyframe_translation=0, keyframe_rotation_deg=0)
    for mapper in (default, every):
        mapper.reset(SCENE)
        for step in range(4):  # the rig moves 0.2 m a step: every second step reaches 0.3 m
            mapper.update(make_frames(step))
    assert (default.keyframes, every.keyframes) == (2, 4)
    scheduled = make_mapper("gpocc", checkpoint=checkpoint, keyframe_every=3)  # replaces the motion rule
    assert scheduled.config.keyframe_translation == scheduled.config.keyframe_rotation_deg == 0
    scheduled.reset(SCENE)
    for step in range(4):
        scheduled.update(make_frames(step))
    assert scheduled.keyframes == 2  # steps 0 and 3


def test_bad_arguments_fail_at_construction_naming_mapper_kwargs(tmp_path, checkpoint):
    with pytest.raises(FileNotFoundError, match=r"none\.pt does not exist"):
        make_mapper("gpocc", checkpoint=str(tmp_path / "none.pt"))
    with pytest.raises(
        ValueError, match=r"unknown mapper_kwargs \['image_sise'\]; valid keys are .*'image_size'"
    ):
        make_mapper("gpocc", checkpoint=checkpoint, image_sise=(32, 32))
    with pytest.raises(ValueError, match=r"invalid mapper_kwargs.*image_size"):
        make_mapper("gpocc", checkpoint=checkpoint, image_size=(30, 30))
    with pytest.raises(
        ValueError, match=r"mapper='oracle': unknown mapper_kwargs \['bogus'\]; valid keys are"
    ):
        make_mapper("oracle", bogus=1)
    with pytest.raises(ValueError, match=r"mapper='oracle': invalid mapper_kwargs.*pixel_stride"):
        make_mapper("oracle", pixel_stride=0)


_FORKED_VECTOR_ENV = """
import torch, gymnasium as gym, gpocc_env  # noqa: F401
torch.set_num_threads(2)
a = torch.randn(512, 512)
for _ in range(3):
    (a @ a).sum(); torch.randn(4_000_000).add_(1)  # the parent's OpenMP pool is now in use
envs = gym.make_vec(
    "GPOcc/Explore-v0", num_envs=2, vectorization_mode="async", mapper="gpocc",
    mapper_kwargs={"checkpoint": CHECKPOINT, "image_size": (32, 32)},
    camera={"width": 32, "height": 32}, scene="two_room",
)
obs, _ = envs.reset(seed=0)
envs.step(envs.action_space.sample())
envs.close()
print("ok", obs["map"].shape)
"""


def test_async_vector_env_with_the_learned_mapper_does_not_hang_under_fork(checkpoint):
    # A subprocess: the deadlock needs a parent that used torch's threads, then os.fork (Linux default).
    code = textwrap.dedent(_FORKED_VECTOR_ENV).replace("CHECKPOINT", repr(checkpoint))
    try:
        done = subprocess.run(
            [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=240
        )
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"AsyncVectorEnv with mapper='gpocc' hung (> 240 s): {exc.stderr}")
    assert done.returncode == 0, done.stderr[-3000:]
    assert "ok (2, 64, 64, 3)" in done.stdout
