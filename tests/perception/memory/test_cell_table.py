"""The memory's dense cell table (the fast twin) against the cell hashes (the reference)."""

from __future__ import annotations

import pytest
import torch

from perception.gaussians import Gaussians, normalize
from perception.memory import GaussianMemory, MemoryConfig

DT = torch.float64
ORIGIN = (-0.4, -0.4, -0.24)
BOX = (20, 18, 12)  # cells of 0.08 m from ORIGIN


def frames(seed: int, count: int, n: int = 600) -> list[Gaussians]:
    """Frames that overlap heavily (so both fusion and the budget act), means inside the box."""
    gen = torch.Generator().manual_seed(seed)
    out = []
    for _ in range(count):
        centre = torch.tensor([0.4, 0.3, 0.2], dtype=DT) + 0.1 * torch.randn(3, generator=gen, dtype=DT)
        means = centre + 0.25 * torch.randn(n, 3, generator=gen, dtype=DT)
        lo, extent = torch.tensor(ORIGIN, dtype=DT), 0.08 * torch.tensor(BOX, dtype=DT)
        means = lo + torch.remainder(means - lo, extent)  # wrapped into the box, no two on one plane
        out.append(
            Gaussians(
                means,
                0.01 + 0.04 * torch.rand(n, 3, generator=gen, dtype=DT),
                normalize(torch.randn(n, 4, generator=gen, dtype=DT)),
                0.1 + 0.9 * torch.rand(n, generator=gen, dtype=DT),
                2.0 * torch.randn(n, 11, generator=gen, dtype=DT),
            )
        )
    return out


def sorted_rows(g: Gaussians) -> torch.Tensor:  # [N, 22] rows ordered by their means
    rows = torch.cat([g.means, g.scales, g.rotations.abs(), g.opacities[:, None], g.semantics], dim=1)
    order = torch.argsort(rows[:, 0] * 1e6 + rows[:, 1] * 1e3 + rows[:, 2])
    return rows[order]


def run(
    table: bool, seq: list[Gaussians], budget: int = 3, drop_every: int = 0
) -> tuple[GaussianMemory, list]:
    mem = GaussianMemory(MemoryConfig(cell_budget=budget), dtype=DT, track_changes=True)
    mem.reset(cell_origin=ORIGIN, cell_box=BOX if table else None)
    stats = []
    for i, f in enumerate(seq):
        s = mem.update(f)
        stats.append((s.num_pairs, s.num_fused, s.num_inserted, s.num_budget_merged, s.memory_size))
        if drop_every and i % drop_every == drop_every - 1:  # free-space carving: remove a third
            mem.drop(torch.arange(len(mem)) % 3 == 0)
    return mem, stats


@pytest.mark.parametrize("budget", [1, 3, 4])
def test_the_table_gives_the_memory_of_the_hashes(budget: int):
    seq = frames(seed=budget, count=8)
    (hashed, s_hash), (dense, s_table) = run(False, seq, budget), run(True, seq, budget)
    assert s_table == s_hash  # the same fusions, insertions and budget merges at every step
    assert sum(s[3] for s in s_hash) > 0 and sum(s[1] for s in s_hash) > 0  # both rules acted
    torch.testing.assert_close(
        sorted_rows(dense.gaussians), sorted_rows(hashed.gaussians), rtol=0, atol=1e-12
    )


def test_the_table_survives_drops_and_compactions():
    seq = frames(seed=7, count=12, n=900)
    (hashed, s_hash), (dense, s_table) = run(False, seq, 2, drop_every=3), run(True, seq, 2, drop_every=3)
    assert s_table == s_hash
    torch.testing.assert_close(
        sorted_rows(dense.gaussians), sorted_rows(hashed.gaussians), rtol=0, atol=1e-12
    )
    # the table's rows hold exactly the live slots, each once, in the cell of its mean
    table = dense._table
    rows = table.rows[table.rows >= 0].long()
    alive = dense._store.alive_indices()
    assert torch.equal(torch.sort(rows).values, alive)
    cells, inside = table.cells_of(dense._store.means(alive))
    assert bool(inside.all())
    assert torch.equal(table.cell_of_slot(alive), cells)


def test_means_outside_the_box_are_rejected_and_in_cell_box_tells_which():
    mem = GaussianMemory(MemoryConfig(), dtype=DT)
    mem.reset(cell_origin=ORIGIN, cell_box=BOX)
    g = frames(seed=1, count=1, n=10)[0]
    g.means[3] = torch.tensor([5.0, 0.0, 0.0], dtype=DT)
    assert mem.in_cell_box(g.means).tolist() == [i != 3 for i in range(10)]
    with pytest.raises(ValueError, match="1 of 10 means lie outside the dense cell box"):
        mem.update(g)
    mem.update(g[mem.in_cell_box(g.means)])
    assert len(mem) == 9


def test_cell_box_needs_the_bounded_mode():
    with pytest.raises(ValueError, match="bounded mode"):
        GaussianMemory(MemoryConfig(mode="paper")).reset(cell_origin=ORIGIN, cell_box=BOX)
    with pytest.raises(ValueError, match="3 positive"):
        GaussianMemory(MemoryConfig()).reset(cell_origin=ORIGIN, cell_box=(4, 0, 2))
