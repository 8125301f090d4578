"""The spatial hash and the radius-neighbour search against brute force."""

from __future__ import annotations

import random

import torch

from perception.memory.cell_hash import CellHash, cell_keys
from perception.memory.neighbours import ball_cell_keys, nearest_k_per_group, radius_pairs


def test_hash_matches_a_dict_through_inserts_moves_removals_and_rebuilds():
    rng = random.Random(0)
    gen = torch.Generator().manual_seed(0)
    h = CellHash(table_size=16)  # tiny table: forces growth and rebuilds
    ref: dict[int, int] = {}
    size = 0
    for it in range(40):
        if size and it % 3 == 0:  # move some members to other cells
            moved = torch.unique(torch.randint(0, size, (min(size, 40),), generator=gen))
            keys = cell_keys(torch.randint(-4, 4, (moved.numel(), 3), generator=gen))
            h.insert(moved, keys)
            ref.update(zip(moved.tolist(), keys.tolist(), strict=True))
        if size and it % 4 == 1:  # remove some
            removed = torch.unique(torch.randint(0, size, (15,), generator=gen))
            h.remove(removed)
            for m in removed.tolist():
                ref.pop(m, None)
        n = rng.randint(1, 200)
        members = torch.arange(size, size + n)
        keys = cell_keys(torch.randint(-4, 4, (n, 3), generator=gen))
        h.insert(members, keys)
        ref.update(zip(members.tolist(), keys.tolist(), strict=True))
        size += n
        assert len(h) == len(ref)
    queries = cell_keys(torch.randint(-5, 5, (150, 3), generator=gen))
    q, m = h.query(queries)
    got = sorted(zip(q.tolist(), m.tolist(), strict=True))
    expected = sorted((i, mm) for i, k in enumerate(queries.tolist()) for mm, k2 in ref.items() if k2 == k)
    assert got == expected and len(got) > 100


def test_ball_cells_are_distinct_and_cover_the_ball():
    pts = torch.rand(500, 3, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    idx, keys = ball_cell_keys(pts, 0.02, 0.04)
    pairs = set(zip(idx.tolist(), keys.tolist(), strict=True))
    assert len(pairs) == idx.numel()  # no duplicate (point, cell)
    counts = torch.bincount(idx, minlength=500)
    assert int(counts.min()) >= 1 and int(counts.max()) <= 8
    # every point of each ball lies in one of its cells
    offsets = torch.randn(500, 3, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    probe = pts + 0.0199 * offsets / offsets.norm(dim=-1, keepdim=True)
    probe_keys = cell_keys(torch.floor(probe / 0.04).long())
    for i in range(500):
        assert (i, int(probe_keys[i])) in pairs


def test_radius_pairs_equal_brute_force_and_nearest_k():
    gen = torch.Generator().manual_seed(3)
    memory_means = torch.rand(3000, 3, generator=gen, dtype=torch.float64) * 0.5
    new_means = torch.rand(800, 3, generator=gen, dtype=torch.float64) * 0.5
    h = CellHash()
    h.insert(torch.arange(3000), cell_keys(torch.floor(memory_means / 0.04).long()))
    m, n, d = radius_pairs(new_means, lambda s: memory_means[s], h, 0.02, 0.04)
    brute = torch.nonzero(torch.cdist(memory_means, new_means) <= 0.02)
    assert sorted(zip(m.tolist(), n.tolist(), strict=True)) == sorted(map(tuple, brute.tolist()))
    keep = nearest_k_per_group(m, d, 3)
    for i in torch.unique(m)[:200].tolist():
        sel = m == i
        ds = d[sel].sort().values
        assert int(keep[sel].sum()) == min(3, int(sel.sum()))
        assert float(d[sel & keep].max()) <= float(ds[min(2, ds.numel() - 1)])
