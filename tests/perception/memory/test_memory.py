"""Tests for the incremental Gaussian memory (paper sec:online) and its bounded mode."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from gpocc_env.core.grid import VoxelGridSpec
from perception.gaussians import Gaussians, normalize
from perception.memory import GaussianMemory, MemoryConfig
from perception.memory.neighbours import search_cell_keys
from perception.splatting import SplatConfig, gaussians_to_occupancy

DT = torch.float64


def make(means, scales=0.03, opacity=0.8, logits=None, rotations=None) -> Gaussians:
    means = torch.as_tensor(means, dtype=DT).reshape(-1, 3)
    n = means.shape[0]
    scales = (
        torch.as_tensor(scales, dtype=DT).expand(n, 3).clone()
        if not torch.is_tensor(scales) or scales.dim() < 2
        else scales
    )
    rot = (
        rotations if rotations is not None else torch.tensor([[1.0, 0, 0, 0]], dtype=DT).expand(n, 4).clone()
    )
    op = torch.as_tensor(opacity, dtype=DT).expand(n).clone()
    lg = logits if logits is not None else torch.zeros(n, 11, dtype=DT)
    return Gaussians(means, scales, rot, op, torch.as_tensor(lg, dtype=DT).reshape(n, 11))


def lattice_frame(spacing: float = 0.1, shape=(8, 6, 5), seed: int = 0) -> Gaussians:
    gen = torch.Generator().manual_seed(seed)
    axes = [torch.arange(s, dtype=DT) * spacing for s in shape]
    pts = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3) + 0.04
    n = pts.shape[0]
    return Gaussians(
        pts + 0.005 * torch.randn(n, 3, generator=gen, dtype=DT),
        0.02 + 0.03 * torch.rand(n, 3, generator=gen, dtype=DT),
        normalize(torch.randn(n, 4, generator=gen, dtype=DT)),
        0.2 + 0.8 * torch.rand(n, generator=gen, dtype=DT),
        2.0 * torch.randn(n, 11, generator=gen, dtype=DT),
    )


def memory(**kw) -> GaussianMemory:
    return GaussianMemory(MemoryConfig(**kw), dtype=DT)


GRID = VoxelGridSpec(np.zeros(3), 0.08, (12, 10, 8))


@pytest.mark.parametrize("mode", ["paper", "bounded"])
def test_fusing_identical_frames_keeps_the_scene_occupancy(mode: str):
    frame = lattice_frame()
    mem = memory(mode=mode)
    mem.update(frame)
    before = mem.occupancy(GRID)
    stats = mem.update(frame)
    assert stats.num_inserted == 0 and stats.num_fused == len(frame)
    assert len(mem) == len(frame)
    torch.testing.assert_close(mem.occupancy(GRID), before, rtol=0, atol=1e-9)
    torch.testing.assert_close(before, gaussians_to_occupancy(frame, GRID), rtol=0, atol=1e-9)


def test_fusion_weights_follow_gamma_and_confidence():
    gamma = 0.1
    la = torch.zeros(1, 11, dtype=DT)
    la[0, 2] = 3.0
    lb = torch.zeros(2, 11, dtype=DT)
    lb[0, 5], lb[1, 1] = 1.0, 2.0
    old = make([[1.0, 1.0, 1.0]], scales=0.03, opacity=0.9, logits=la)
    new = make([[1.01, 1.0, 1.0], [1.0, 0.985, 1.0]], scales=0.05, opacity=0.3, logits=lb)
    mem = memory(mode="paper", gamma=gamma)
    mem.update(old)
    stats = mem.update(new)
    assert stats.num_fused == 1 and stats.num_inserted == 0 and len(mem) == 1
    p_old, p_new = old.confidence(), new.confidence()
    w_old, w_new = gamma * p_old, (1 - gamma) * p_new
    total = w_old.sum() + w_new.sum()
    fused = mem.gaussians
    expected_mean = (w_old[:, None] * old.means + (w_new[:, None] * new.means).sum(0)) / total
    torch.testing.assert_close(fused.means, expected_mean)
    torch.testing.assert_close(fused.opacities, (w_old * 0.9 + w_new.sum() * 0.3) / total)
    torch.testing.assert_close(fused.semantics, (w_old[:, None] * la + (w_new[:, None] * lb).sum(0)) / total)
    expected_cov = (w_old * 0.03**2 + w_new.sum() * 0.05**2) / total * torch.eye(3, dtype=DT)
    torch.testing.assert_close(fused.covariances()[0], expected_cov)
    # gamma < 0.5 favours the new frame: the mean moved most of the way
    assert float((fused.means - old.means).norm()) > 0.5 * float((new.means.mean(0) - old.means).norm())


def test_at_most_k_nearest_neighbours_and_the_rest_inserted():
    mem = memory(mode="paper", max_neighbours=3)
    mem.update(make([[0.0, 0.0, 0.0]]))
    offsets = torch.tensor(
        [[0.004, 0, 0], [0, 0.008, 0], [0, 0, 0.012], [0.016, 0, 0], [0, 0.019, 0]], dtype=DT
    )
    far = torch.tensor([[0.5, 0.5, 0.5]], dtype=DT)
    stats = mem.update(make(torch.cat([offsets, far])))
    assert stats.num_pairs == 3 and stats.num_fused == 1
    assert stats.num_inserted == 3  # the two farther neighbours and the far Gaussian
    assert len(mem) == 4
    kept = mem.gaussians.means
    for m in (offsets[3], offsets[4], far[0]):
        assert bool(((kept - m).norm(dim=-1) < 1e-12).any())


def test_a_new_gaussian_near_several_memory_gaussians_feeds_each_and_is_not_inserted():
    mem = memory(mode="paper")
    mem.update(make([[0.0, 0.0, 0.0], [0.03, 0.0, 0.0]]))
    stats = mem.update(make([[0.015, 0.0, 0.0]]))
    assert stats.num_fused == 2 and stats.num_pairs == 2 and stats.num_inserted == 0
    means = mem.gaussians.means[:, 0].sort().values
    w_old, w_new = 0.1, 0.9  # equal confidences: gamma-weights only
    torch.testing.assert_close(means, torch.tensor([w_new * 0.015, w_old * 0.03 + w_new * 0.015], dtype=DT))


def test_quaternion_sign_does_not_change_the_fused_covariance():
    q = normalize(torch.tensor([[0.3, 0.5, -0.2, 0.7]], dtype=DT))
    s = torch.tensor([[0.02, 0.05, 0.03]], dtype=DT)
    a = memory(mode="paper")
    a.update(make([[0.0, 0, 0]], scales=s, rotations=q))
    a.update(make([[0.0, 0, 0]], scales=s, rotations=-q))
    torch.testing.assert_close(
        a.gaussians.covariances(), make([[0.0, 0, 0]], scales=s, rotations=q).covariances()
    )


def test_bounded_mode_stays_bounded_and_paper_mode_grows():
    cfg = {"cell_size": 0.08, "cell_budget": 3}
    bounded, paper = memory(mode="bounded", **cfg), memory(mode="paper")
    seen_cells = []
    for t in range(12):
        frame = lattice_frame(spacing=0.05, shape=(10, 8, 2), seed=t)
        frame.means += 0.02 * torch.randn(
            frame.means.shape, generator=torch.Generator().manual_seed(100 + t), dtype=DT
        )
        bounded.update(frame)
        paper.update(frame)
        seen_cells.append(search_cell_keys(frame.means, 0.08))
    g = bounded.gaussians
    keys = search_cell_keys(g.means, 0.08)
    _, per_cell = torch.unique(keys, return_counts=True)
    assert int(per_cell.max()) <= 3
    assert len(bounded) <= 3 * per_cell.numel()
    assert len(paper) > 2 * len(bounded)
    # proportional to the observed volume: at most the budget per cell any frame ever touched
    assert len(bounded) <= 3 * torch.unique(torch.cat(seen_cells)).numel()
    # the hashes still describe the memory after merges and compactions
    probe = lattice_frame(spacing=0.05, shape=(10, 8, 2), seed=99)
    from perception.memory.neighbours import radius_pairs

    m, _, _ = radius_pairs(probe.means, bounded._store.means, bounded._search, 0.02, 0.04)
    alive = bounded._store.alive_indices()
    brute = torch.cdist(bounded._store.means(alive), probe.means) <= 0.02
    assert int(brute.sum()) == m.numel()
    assert bool(bounded._store._alive[m].all())


def test_occupancy_of_a_sub_region_equals_the_crop_of_the_full_grid():
    mem = memory()
    mem.update(lattice_frame(spacing=0.1, shape=(14, 12, 9)))
    full = mem.occupancy(GRID, SplatConfig())
    sub_grid = GRID.crop(np.array([6, 5, 4]), np.array([11, 9, 7]))
    sub = mem.occupancy(sub_grid, SplatConfig())
    torch.testing.assert_close(sub, full[6:11, 5:9, 4:7], rtol=0, atol=1e-9)
    assert len(mem.crop(sub_grid)) < len(mem)


def test_reset_empty_frames_and_bad_input():
    mem = memory()
    mem.update(lattice_frame())
    mem.reset()
    assert len(mem) == 0
    stats = mem.update(Gaussians.empty(dtype=DT))
    assert stats.num_new == 0 and len(mem) == 0
    torch.testing.assert_close(mem.occupancy(GRID)[..., 0], torch.ones(GRID.shape, dtype=DT))
    with pytest.raises(TypeError, match="Gaussians"):
        mem.update("frame")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="gamma"):
        MemoryConfig(gamma=1.5)
    with pytest.raises(ValueError, match="mode"):
        MemoryConfig(mode="grow")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown keys"):
        MemoryConfig.from_dict({"radius": 0.02})


def test_drop_removes_the_masked_gaussians_and_frees_their_neighbourhood():
    mem = GaussianMemory(MemoryConfig(), dtype=DT)
    mem.update(make([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]]))
    assert mem.drop(torch.tensor([False, True, False])) == 1
    assert sorted(mem.gaussians.means[:, 0].tolist()) == [0.0, 2.0]
    assert torch.equal(mem.means, mem.gaussians.means)  # the means-only accessor: same rows, same order
    # the dropped one is gone from the neighbour hash too: a new Gaussian there is inserted, not fused
    stats = mem.update(make([[1.0, 0, 0.005]]))
    assert stats.num_inserted == 1 and stats.num_fused == 0 and len(mem) == 3
    with pytest.raises(ValueError, match="one per Gaussian"):
        mem.drop(torch.tensor([True]))


def _rows(g: Gaussians) -> list[tuple[float, ...]]:
    rows = torch.cat([g.means, g.scales, g.rotations, g.opacities[:, None], g.semantics], -1)
    return sorted(tuple(r) for r in rows.tolist())


def test_the_change_journal_replays_to_the_memory(monkeypatch):
    """Mirror = old memory - gone + appeared, over fusions, budget merges, drops and compactions."""
    import perception.memory.memory as memory_module

    monkeypatch.setattr(memory_module, "_MIN_COMPACT", 0)  # compact as soon as dead slots outnumber live
    mem = GaussianMemory(MemoryConfig(cell_budget=2), dtype=DT, track_changes=True)
    mirror: list[tuple[float, ...]] = []
    gen = torch.Generator().manual_seed(3)
    compactions = 0
    for step in range(8):
        frame = lattice_frame(seed=step)
        frame = frame[torch.randperm(len(frame), generator=gen)[: 150 + 20 * step]]
        mem.update(frame)
        size_before = mem._store.size
        if step % 3 == 2:
            mem.drop(torch.rand(len(mem), generator=gen) < 0.7)
        compactions += mem._store.size < size_before
        gone, appeared = mem.take_changes()
        for row in _rows(gone):
            mirror.remove(row)  # raises if the journal names a Gaussian that was not there
        mirror = sorted(mirror + _rows(appeared))
        assert mirror == _rows(mem.gaussians)
    assert len(mem) > 0 and compactions >= 1
    gone, appeared = mem.take_changes()
    assert len(gone) == 0 and len(appeared) == 0  # nothing since the last call


def test_appended_and_removed_within_one_window_is_not_a_change():
    mem = GaussianMemory(MemoryConfig(), dtype=DT, track_changes=True)
    mem.update(make([[0.0, 0.0, 0.0]]))
    mem.take_changes()
    mem.update(make([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]))
    mem.drop(torch.tensor([False, True, False]))  # the Gaussian at x = 1 lives and dies in this window
    gone, appeared = mem.take_changes()
    assert len(gone) == 0
    assert _rows(appeared) == _rows(make([[2.0, 0.0, 0.0]]))
    mem.reset()
    gone, appeared = mem.take_changes()
    assert len(gone) == 0 and len(appeared) == 0
    with pytest.raises(RuntimeError, match="track_changes"):
        GaussianMemory(MemoryConfig()).take_changes()


def test_merging_consecutive_gaussians_is_the_moment_merge_of_each_group():
    from perception.memory.fusion import merge_by_moments, merge_consecutive

    g = lattice_frame(seed=2)[torch.arange(48)]
    merged = merge_consecutive(g, 4)
    starts = torch.arange(0, 48, 4)
    rest = torch.tensor([i for i in range(48) if i % 4])
    reference = merge_by_moments(g[starts], g[rest], rest // 4)
    assert len(merged) == 12
    torch.testing.assert_close(merged.means, reference.means)
    torch.testing.assert_close(merged.covariances(), reference.covariances())
    torch.testing.assert_close(merged.opacities, reference.opacities)
    torch.testing.assert_close(merged.semantics, reference.semantics)
    assert merge_consecutive(g, 1) is g
    with pytest.raises(ValueError, match="groups of 5"):
        merge_consecutive(g, 5)


def test_merging_consecutive_kept_gaussians_matches_a_loop_over_groups():
    """With a keep mask each output is the merge of its group's kept Gaussians (forward and backward)."""
    from perception.memory.fusion import merge_consecutive

    g = lattice_frame(seed=3)[torch.arange(48)]
    keep = torch.rand(48, generator=torch.Generator().manual_seed(4)) < 0.5
    keep[:4] = False  # a group with nothing kept is dropped
    keep[4:8] = torch.tensor([False, True, False, False])  # one kept: itself
    means = g.means.clone().requires_grad_(True)
    g = Gaussians(means, g.scales, g.rotations, g.opacities, g.semantics)
    merged = merge_consecutive(g, 4, keep)
    parts = [g[torch.nonzero(keep[i : i + 4]).squeeze(1) + i] for i in range(0, 48, 4)]
    reference = [merge_consecutive(p, len(p)) for p in parts if len(p)]
    assert len(merged) == len(reference) == int(keep.view(12, 4).any(1).sum())
    ref_means = torch.cat([r.means for r in reference])
    torch.testing.assert_close(merged.means, ref_means, rtol=1e-6, atol=1e-7)
    torch.testing.assert_close(
        merged.covariances(), torch.cat([r.covariances() for r in reference]), rtol=1e-5, atol=1e-9
    )
    torch.testing.assert_close(merged.opacities, torch.cat([r.opacities for r in reference]))
    torch.testing.assert_close(merged.means[0], g.means[5])
    (grad,) = torch.autograd.grad(merged.means.square().sum(), means)
    (ref_grad,) = torch.autograd.grad(ref_means.square().sum(), means)
    torch.testing.assert_close(grad, ref_grad, rtol=1e-6, atol=1e-7)
    assert grad[~keep].abs().max() == 0
    torch.testing.assert_close(merge_consecutive(g, 1, keep).means, g.means[keep])
    with pytest.raises(ValueError, match="keep"):
        merge_consecutive(g, 4, keep[:8])


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    budget=st.integers(1, 4),
    origin=st.tuples(*[st.floats(-1.0, 1.0)] * 3),
    frames=st.integers(1, 5),
)
def test_the_budget_bounds_the_gaussians_of_every_cell(seed, budget, origin, frames):
    """Property: after any updates, no budget cell (aligned to ``cell_origin``) holds more than the budget."""
    cell = 0.08
    mem = GaussianMemory(MemoryConfig(cell_budget=budget, cell_size=cell), dtype=DT)
    mem.reset(cell_origin=origin)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(frames):
        n = int(torch.randint(1, 400, (1,), generator=gen))
        means = torch.tensor(origin, dtype=DT) + 0.5 * torch.rand(n, 3, generator=gen, dtype=DT)
        mem.update(make(means, scales=0.01 + 0.05 * torch.rand(n, 3, generator=gen, dtype=DT)))
    cells = torch.floor((mem.means - torch.tensor(origin, dtype=DT)) / cell).long()
    _, counts = torch.unique(cells, dim=0, return_counts=True)
    assert int(counts.max()) <= budget
    assert len(mem) <= budget * len(counts)  # the memory is bounded by the cells holding a mean
