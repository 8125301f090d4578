"""The top-down fast path (``GPOccMapper.columns`` / ``BandColumns``) against the 3D path, and the caches."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gpocc_env.mappers.protocol import labels_from_probs
from perception.gaussians.gaussians import Gaussians
from perception.mapping.columns import BandColumns, diff_rows, occupied_columns_reference
from perception.splatting.config import SplatConfig
from perception.splatting.fields import labels_from_probabilities
from perception.splatting.splat import splat_fields
from tests.perception.mapping.rig import SCENE, make_frames, make_mapper

CONFIG = SplatConfig()


def _random_gaussians(n: int, seed: int, x_range: tuple[float, float] | None = None) -> Gaussians:
    """``n`` Gaussians inside SCENE (optionally within an x range, world metres), a few of them large."""
    gen = torch.Generator().manual_seed(seed)
    lo = torch.tensor(SCENE.origin, dtype=torch.float32)
    ext = torch.tensor(SCENE.extent, dtype=torch.float32)
    means = lo + torch.rand(n, 3, generator=gen) * ext
    if x_range is not None:
        means[:, 0] = x_range[0] + torch.rand(n, generator=gen) * (x_range[1] - x_range[0])
    scales = 0.02 + 0.12 * torch.rand(n, 3, generator=gen)
    scales[: max(1, n // 20)] *= 4.0  # large ones reach several tiles and many layers
    rotations = torch.nn.functional.normalize(torch.randn(n, 4, generator=gen), dim=-1)
    opacities = torch.rand(n, generator=gen)
    semantics = 3.0 * torch.randn(n, 11, generator=gen)
    return Gaussians(means, scales, rotations, opacities, semantics)


@pytest.mark.parametrize("threshold", [None, 0.9])
@pytest.mark.parametrize("band", [slice(0, 16), slice(4, 9), slice(15, 16)])
def test_band_columns_equal_the_whole_grid_splat(band, threshold):
    g = _random_gaussians(300, seed=1)
    occupied = BandColumns(CONFIG, occupancy_threshold=threshold).refresh(g, SCENE, band)
    expected = occupied_columns_reference(g, SCENE, band, CONFIG, threshold)
    assert occupied.shape == SCENE.shape[:2] and 0 < expected.sum() < expected.size
    np.testing.assert_array_equal(occupied, expected)


def test_a_higher_occupancy_threshold_leaves_fewer_occupied_columns():
    g = _random_gaussians(300, seed=1)
    counts = [occupied_columns_reference(g, SCENE, slice(4, 9), CONFIG, t).sum() for t in (0.5, 0.9, 0.99)]
    assert counts[0] > counts[1] > counts[2] > 0


def test_band_running_sums_match_a_fresh_splat():
    """After adds and removals the kept fields equal the splat of the current set (the tolerance)."""
    cols = BandColumns(CONFIG)
    band = slice(3, 12)
    a, b = _random_gaussians(200, seed=5), _random_gaussians(100, seed=6)
    cols.refresh(Gaussians.cat([a, b]), SCENE, band)
    now = Gaussians.cat([a[torch.arange(0, 200, 3)], _random_gaussians(50, seed=7)])
    cols.refresh(now, SCENE, band)
    assert cols.last_splatted < len(now) + 300  # an update, not a rebuild
    fresh = splat_fields(now, SCENE, CONFIG).view(*SCENE.shape, -1)[:, :, band].reshape(-1, 13)
    np.testing.assert_allclose(cols._fields.numpy(), fresh.double().numpy(), rtol=1e-5, atol=1e-5)


def test_diff_rows_is_an_exact_multiset_difference():
    cols = BandColumns(CONFIG)
    base = _random_gaussians(6, seed=8)
    old = Gaussians.cat([base, base[torch.tensor([0])]])  # row 0 twice
    new = Gaussians.cat(
        [base[torch.tensor([0, 2, 3, 4, 5])], _random_gaussians(1, seed=9)]
    )  # 1 gone, a 0 gone
    ob, oh = cols._sorted_rows(old)
    nb, nh = cols._sorted_rows(new)
    gone, appeared = diff_rows(ob, oh, nb, nh)
    assert int(gone.sum()) == 2 and int(appeared.sum()) == 1
    gone_rows = {tuple(r) for r in ob[gone].tolist()}
    assert gone_rows == {tuple(r) for r in cols._sorted_rows(base[torch.tensor([0, 1])])[0].tolist()}
    # a hash collision (all hashes equal) only costs needless work, never a wrong difference
    gone, appeared = diff_rows(ob, torch.zeros_like(oh), nb, torch.zeros_like(nh))
    assert int(gone.sum()) - int(appeared.sum()) == 1


def test_band_columns_splat_only_what_changed_and_stay_exact():
    cols = BandColumns(CONFIG, rebuild_every=100)
    band = slice(2, 10)
    x0 = float(SCENE.origin[0])
    left = _random_gaussians(150, seed=2, x_range=(x0 + 0.1, x0 + 1.0))
    right = _random_gaussians(150, seed=3, x_range=(x0 + 2.9, x0 + 3.7))
    g = Gaussians.cat([left, right])

    def check(g: Gaussians, band: slice = band) -> None:
        np.testing.assert_array_equal(
            cols.refresh(g, SCENE, band), occupied_columns_reference(g, SCENE, band, CONFIG)
        )

    check(g)
    near = cols.last_splatted
    assert 0 < near <= len(g)  # a rebuild: the Gaussians that reach the band
    check(g)
    assert cols.last_splatted == 0  # nothing changed: nothing splatted
    moved = g[torch.arange(len(g))]
    moved.means[-1, 2] = float(SCENE.origin[2]) + 0.8  # one Gaussian moves into the band
    moved.semantics[-2] = -moved.semantics[-2]  # another one changes class
    check(moved)
    assert 2 <= cols.last_splatted <= 4
    pruned = Gaussians.cat([left[torch.arange(0, 150, 2)], moved[torch.arange(150, 300)]])
    check(pruned)
    assert 0 < cols.last_splatted <= 75
    grown = Gaussians.cat([pruned, _random_gaussians(20, seed=4, x_range=(x0 + 1.8, x0 + 2.2))])
    check(grown)
    assert 0 < cols.last_splatted <= 20
    check(grown, slice(0, 5))  # another band: a rebuild
    check(Gaussians.empty())
    assert not cols.refresh(Gaussians.empty(), SCENE, slice(0, 5)).any()


@pytest.mark.parametrize("threshold", [None, 0.6])
def test_mapper_columns_equal_the_3d_path_step_by_step(tmp_path, threshold):
    mapper = make_mapper(
        tmp_path, mapper_kwargs={"columns_rebuild_every": 2, "occupancy_threshold": threshold}
    )
    mapper.reset(SCENE)
    band = slice(3, 11)
    incremental = 0
    for step in range(5):  # steps 2 and 3 update the running sums, step 4 rebuilds them
        mapper.update(make_frames(step))
        occupied, observed = mapper.columns(band)
        incremental += mapper._band_columns._since_rebuild > 0
        labels = mapper.labels()
        probs = torch.from_numpy(mapper.occupancy())
        np.testing.assert_array_equal(labels, labels_from_probabilities(probs, threshold).numpy())
        np.testing.assert_array_equal(occupied, np.any(labels[:, :, band] > 0, axis=2))
        np.testing.assert_array_equal(observed, np.any(mapper.observed(), axis=2))
    assert 0 < occupied.sum() < occupied.size and 0 < observed.sum() < observed.size
    assert incremental >= 2
    if threshold is not None:  # the rule is in force: argmax would label other voxels
        assert (labels_from_probs(mapper.occupancy()) != labels).any()
    mapper.reset(SCENE)
    occupied, observed = mapper.columns(band)
    assert not occupied.any() and not observed.any()


def test_queries_are_cached_until_the_memory_changes(tmp_path):
    mapper = make_mapper(tmp_path)
    mapper.reset(SCENE)
    mapper.update(make_frames(0))
    calls = {"splat": 0, "columns": 0}
    splat, refresh = mapper.memory.occupancy, mapper._band_columns.refresh

    def counting_splat(*args, **kwargs):
        calls["splat"] += 1
        return splat(*args, **kwargs)

    def counting_refresh(*args, **kwargs):
        calls["columns"] += 1
        return refresh(*args, **kwargs)

    mapper.memory.occupancy = counting_splat
    mapper._band_columns.refresh = counting_refresh
    first = mapper.labels()
    first[:] = 99  # callers get copies: the cache is not changed through them
    probs = mapper.occupancy()
    np.testing.assert_array_equal(mapper.labels(), labels_from_probs(probs))
    occ, obs = mapper.columns(slice(2, 8))
    occ[:], obs[:] = True, True
    occ2, obs2 = mapper.columns(slice(2, 8))
    assert not occ2.all() and not obs2.all()
    mapper.observed()[:] = True
    assert not mapper.observed().all()
    assert calls == {"splat": 1, "columns": 1}
    region = SCENE.crop(np.array([2, 2, 0]), np.array([12, 12, 8]))
    mapper.labels(region)
    mapper.labels(region)
    assert calls == {"splat": 2, "columns": 1}  # one more grid, splatted once
    mapper.update(make_frames(1))
    mapper.labels()
    mapper.columns(slice(2, 8))
    assert calls == {"splat": 3, "columns": 2}


def test_columns_checks_its_band(tmp_path):
    mapper = make_mapper(tmp_path)
    with pytest.raises(RuntimeError, match="reset"):
        mapper.columns(slice(0, 4))
    mapper.reset(SCENE)
    mapper.update(make_frames(0))
    with pytest.raises(ValueError, match="step 1"):
        mapper.columns(slice(0, 8, 2))
    with pytest.raises(ValueError, match="slice"):
        mapper.columns(3)  # type: ignore[arg-type]
    occupied, observed = mapper.columns(slice(6, 6))  # an empty band: no voxel with a class
    assert not occupied.any()
    np.testing.assert_array_equal(observed, np.any(mapper.observed(), axis=2))
    full, _ = mapper.columns(slice(0, 100))  # clipped to the grid like NumPy indexing
    np.testing.assert_array_equal(full, np.any(mapper.labels() > 0, axis=2))


def test_band_columns_reject_a_band_outside_the_grid():
    cols = BandColumns(CONFIG)
    for band in (slice(5, 5), slice(-1, 3), slice(0, 17), slice(0, 8, 2), slice(None, 4)):
        with pytest.raises(ValueError, match="band"):
            cols.refresh(_random_gaussians(5, seed=0), SCENE, band)
