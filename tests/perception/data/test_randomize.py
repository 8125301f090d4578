"""Domain-randomised data sets: opt-in, and a plain build stays byte-identical to the one before it existed."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from perception.data import DatasetConfig
from perception.data.randomize import DomainRandomization, draw_sequence, randomization_rng
from perception.data.sequence import build_sequence

# sha256 of build_sequence(DatasetConfig(split="val", num_scenes=1, frames_per_sequence=2, image_size=32), 0),
# arrays in key order, computed with the code before domain randomisation was added (commit 1a3fde6).
PLAIN_VAL_SEQUENCE_SHA256 = "d1f62b71c79b3f3e5631c7283271e49a37d142fe6e7f17fdce4988ba4f18c404"


def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        h.update(k.encode())
        h.update(np.ascontiguousarray(arrays[k]).tobytes())
    return h.hexdigest()


def _config(**changes) -> DatasetConfig:
    return DatasetConfig(
        split="val", num_scenes=1, out_dir="unused", frames_per_sequence=2, image_size=32, **changes
    )


def test_a_plain_sequence_is_byte_identical_to_the_one_before_randomisation_existed():
    assert _digest(build_sequence(_config(), 0)) == PLAIN_VAL_SEQUENCE_SHA256


def test_a_plain_manifest_config_has_no_randomize_key_and_a_randomised_one_round_trips():
    assert "randomize" not in _config().content_dict()
    r = DomainRandomization(probability=0.5, hfov_deg=(70.0, 80.0))
    c = _config(randomize=r)
    d = c.content_dict()
    assert d["randomize"]["hfov_deg"] == [70.0, 80.0] and isinstance(d["randomize"]["scene"]["clutter"], list)
    back = DatasetConfig.from_dict({**d, "out_dir": "x"})
    assert back.randomize == r and back.content_dict() == d
    with pytest.raises(ValueError, match="unknown keys"):
        DomainRandomization.from_dict({"fov": 1})
    with pytest.raises(ValueError, match="probability"):
        DomainRandomization(probability=2.0)


def test_a_randomised_sequence_is_deterministic_and_differs_from_the_plain_one():
    r = DomainRandomization(hfov_deg=(70.0, 70.0))
    a = build_sequence(_config(randomize=r), 0)
    assert _digest(a) != PLAIN_VAL_SEQUENCE_SHA256
    assert a["intrinsics"][0, 0, 0] == pytest.approx(16.0 / np.tan(np.radians(35.0)), rel=1e-5)
    assert _digest(build_sequence(_config(randomize=r), 0)) == _digest(a)
    # probability 0: every sequence is the plain one
    assert (
        _digest(build_sequence(_config(randomize=DomainRandomization(probability=0.0)), 0))
        == PLAIN_VAL_SEQUENCE_SHA256
    )


def test_sequence_draws_stay_in_their_ranges():
    cfg = DomainRandomization()
    for s in range(20):
        d = draw_sequence(randomization_rng(0, s), cfg)
        assert cfg.camera_height[0] <= d.camera_height <= cfg.camera_height[1]
        assert cfg.hfov_deg[0] <= d.hfov_deg <= cfg.hfov_deg[1]
        assert np.linalg.norm(d.light_dir) == pytest.approx(1.0) and d.light_dir[2] > 0
