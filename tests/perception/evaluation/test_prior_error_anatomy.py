"""benchmarks/prior_error_anatomy.py: its edge blocks, floor contacts and scale oracle against loops."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import torch

_PATH = Path(__file__).resolve().parents[3] / "benchmarks" / "prior_error_anatomy.py"
_spec = importlib.util.spec_from_file_location("prior_error_anatomy", _PATH)
anatomy = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(anatomy)


def test_edge_blocks_match_a_block_loop() -> None:
    g = torch.Generator().manual_seed(0)
    depth = 2.0 + 0.05 * torch.rand(2, 12, 16, generator=g)  # planar up to 2.5 %
    depth[0, 0:4, 4:8] = torch.where(torch.arange(4).view(4, 1) < 2, 2.0, 3.0).expand(4, 4)  # a step
    depth[1, 5, 9] = 0.0  # a hole
    depth[1, 8:12, 12:16] += 0.3 * torch.rand(4, 4, generator=g)  # a 0-15 % spread
    got = anatomy.edge_blocks(depth, spread=0.1)
    assert got.shape == (2, 3, 4)
    for n in range(2):
        for i in range(3):
            for j in range(4):
                block = depth[n, 4 * i : 4 * i + 4, 4 * j : 4 * j + 4]
                hit = block[block > 0]
                want = bool((block == 0).any()) or float(hit.max() - hit.min()) > 0.1 * float(hit.min())
                assert bool(got[n, i, j]) == want, (n, i, j)
    assert got[0, 0, 1] and got[1, 1, 2] and not got[0, 2, 2]


def test_floor_contacts_match_a_column_loop() -> None:
    g = torch.Generator().manual_seed(1)
    n, h, w = 3, 7, 5
    rho = 0.5 + 4 * torch.rand(n, h, w, generator=g)
    floor = 0.5 + 4 * torch.rand(n, h, w, generator=g)
    is_floor = torch.rand(n, h, w, generator=g) < 0.3
    nearest, best = anatomy.floor_contact_error(rho, floor, is_floor)
    for b in range(n):
        for r in range(h):
            for c in range(w):
                rows = [k for k in range(r, h) if is_floor[b, k, c]]
                want_near = abs(float(floor[b, rows[0], c] - rho[b, r, c])) if rows else math.inf
                want_best = min((abs(float(floor[b, k, c] - rho[b, r, c])) for k in rows), default=math.inf)
                assert math.isclose(float(nearest[b, r, c]), want_near, abs_tol=1e-6), (b, r, c)
                assert math.isclose(float(best[b, r, c]), want_best, abs_tol=1e-6), (b, r, c)
    # a floor cell is its own nearest contact, exact when its floor distance is its own
    rho2 = torch.where(is_floor, floor, rho)
    near2, _ = anatomy.floor_contact_error(rho2, floor, is_floor)
    assert torch.all(near2[is_floor] == 0)


def test_scale_oracle_removes_a_per_frame_scale_only() -> None:
    g = torch.Generator().manual_seed(2)
    target = 1 + 3 * torch.rand(2, 4, 4, generator=g)
    valid = torch.ones_like(target, dtype=torch.bool)
    scaled = target * torch.tensor([1.3, 0.8]).view(2, 1, 1)  # a pure scale error per frame
    assert float(anatomy.scale_oracle_error(scaled, target, valid).max()) < 1e-5
    noisy = scaled + 0.2 * torch.rand(2, 4, 4, generator=g)
    left = anatomy.scale_oracle_error(noisy, target, valid)
    assert 1e-3 < float(left.mean()) < float((noisy - target).abs().mean())
