"""benchmarks/degraded_depth.py: the depth moved a fraction of the way to a prior's, against a per-pixel loop."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import torch
from torch import nn

from perception.priors.base import PriorOutput
from perception.priors.sensor_depth import downsample_depth_to_range

_PATH = Path(__file__).resolve().parents[3] / "benchmarks" / "degraded_depth.py"
_spec = importlib.util.spec_from_file_location("degraded_depth", _PATH)
degraded_depth = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(degraded_depth)


class _FixedPrior(nn.Module):
    """Predicts a given ``[T, 1, H/4, W/4]`` range whatever the image, batch after batch in order."""

    uses_pose = False

    def __init__(self, predicted: torch.Tensor) -> None:
        super().__init__()
        self.predicted = predicted
        self.next = 0

    def forward(self, images: torch.Tensor, intrinsics: torch.Tensor) -> PriorOutput:
        p = self.predicted[self.next : self.next + images.shape[0]]
        self.next += images.shape[0]
        return PriorOutput(p, p, p, torch.ones_like(p, dtype=torch.bool), p)


def _sequence(rng: np.random.Generator, t: int = 3, h: int = 16, w: int = 20) -> dict[str, np.ndarray]:
    depth = rng.uniform(0.5, 6.0, size=(t, h, w)).astype(np.float32)
    depth[0, :4, :4] = 0.0  # a block with no hit
    depth[1, 5, 7] = 0.0  # one missing pixel inside a block
    k = np.array([[12.0, 0, w / 2], [0, 12.0, h / 2], [0, 0, 1]], dtype=np.float32)
    return {
        "rgb": rng.integers(0, 255, size=(t, h, w, 3), dtype=np.uint8),
        "depth": depth,
        "intrinsics": np.repeat(k[None], t, axis=0),
    }


def _reference(arrays: dict[str, np.ndarray], predicted: np.ndarray, alpha: float) -> np.ndarray:
    k = torch.from_numpy(arrays["intrinsics"])
    target, valid = downsample_depth_to_range(torch.from_numpy(arrays["depth"]), k)
    target, valid = target.numpy(), valid.numpy()
    out = arrays["depth"].copy()
    t, h, w = out.shape
    for f in range(t):
        for y in range(h):
            for x in range(w):
                by, bx = y // 4, x // 4
                if out[f, y, x] <= 0 or not valid[f, 0, by, bx]:
                    continue
                ratio = predicted[f, 0, by, bx] / target[f, 0, by, bx]
                out[f, y, x] *= 1.0 + alpha * (ratio - 1.0)
    return out


def test_degraded_depth_matches_a_per_pixel_loop():
    rng = np.random.default_rng(3)
    arrays = _sequence(rng)
    predicted = torch.from_numpy(rng.uniform(0.5, 6.0, size=(3, 1, 4, 5)).astype(np.float32))
    for alpha in (0.0, 0.5, 1.0):
        got = degraded_depth.degrade_depth(_FixedPrior(predicted), arrays, alpha, batch=2)
        np.testing.assert_allclose(got, _reference(arrays, predicted.numpy(), alpha), rtol=1e-5, atol=1e-6)
    assert np.array_equal(got == 0, arrays["depth"] == 0)  # no hit stays no hit


def test_alpha_scales_the_range_error():
    rng = np.random.default_rng(4)
    arrays = _sequence(rng)
    arrays["depth"][arrays["depth"] == 0] = 2.0  # every block valid, so each error is exact
    k = torch.from_numpy(arrays["intrinsics"])
    target, _ = downsample_depth_to_range(torch.from_numpy(arrays["depth"]), k)
    predicted = target * 1.2  # the prior overestimates every range by 20 %
    errors = {}
    for alpha in (0.25, 1.0):
        got = degraded_depth.degrade_depth(_FixedPrior(predicted), arrays, alpha)
        errors[alpha] = degraded_depth.range_error(arrays["depth"], got, arrays["intrinsics"])
    np.testing.assert_allclose(errors[1.0], (0.2 * target).flatten().numpy(), rtol=1e-4)
    np.testing.assert_allclose(errors[0.25], errors[1.0] / 4, rtol=1e-4)
