"""The learned mapper's running occupancy field against the from-scratch splat of the same memory."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from perception.splatting.ellipsoid import ellipsoid_fields, reaches_grid
from perception.splatting.fields import compose_probabilities, labels_from_probabilities
from tests.perception.mapping.rig import SCENE, make_frames, make_mapper


def _from_scratch(mapper) -> tuple[torch.Tensor, np.ndarray]:  # -> ([V, 13] float64, [X, Y, Z] uint8)
    config = mapper.splat
    fields = ellipsoid_fields(mapper.memory.gaussians, SCENE, config)
    probs = compose_probabilities(fields.float(), SCENE.shape, config.eps)
    labels = labels_from_probabilities(probs, mapper.config.occupancy_threshold).to(torch.uint8).numpy()
    return fields, labels


# The running field sums in float32 (perception/mapping/field.py): ~sqrt(n) 6e-8 of the largest sum
# after n updates of a voxel; 1e-5 of the largest sum holds with a wide margin over these episodes.
SUMS_RTOL_OF_MAX = 1e-5
NEAR_TIE = 1e-4  # decision margins below this may go either way between float32 and float64 sums


def assert_sums_close(running: torch.Tensor, scratch: torch.Tensor) -> None:
    """The running float32 sums against the from-scratch float64 ones, within the stated tolerance."""
    assert running.dtype == torch.float32 and scratch.dtype == torch.float64
    atol = SUMS_RTOL_OF_MAX * float(scratch.abs().max().clamp_min(1.0))
    torch.testing.assert_close(running.double(), scratch, rtol=0.0, atol=atol)


def assert_labels_match(mapper, scratch: torch.Tensor, labels: np.ndarray) -> None:
    """Labels equal to the from-scratch ones wherever the decision is not a near tie."""
    config, tau = mapper.model.config.splat, mapper.config.occupancy_threshold
    probs = compose_probabilities(scratch.float(), SCENE.shape, config.eps)
    if tau is None:  # argmax of 12: the gap between the two largest
        top = probs.topk(2, dim=-1).values
        margin = top[..., 0] - top[..., 1]
    else:  # occupied when 1 - p_empty > tau, and then the argmax of the 11 classes
        occ = 1.0 - probs[..., 0]
        sem = probs[..., 1:].topk(2, dim=-1).values
        margin = (occ - tau).abs()
        margin = torch.where(occ > tau, torch.minimum(margin, sem[..., 0] - sem[..., 1]), margin)
    clear = (margin > NEAR_TIE).numpy()
    np.testing.assert_array_equal(mapper.labels()[clear], labels[clear])
    assert clear.mean() > 0.99  # the exception stays an exception


def _mean_histogram(mapper) -> np.ndarray:  # -> [V] int
    idx, inside = SCENE.world_to_index(mapper.memory.means.double().numpy())
    flat = np.ravel_multi_index(idx[inside].T, SCENE.shape)
    return np.bincount(flat, minlength=SCENE.num_voxels)


@pytest.mark.parametrize("threshold", [None, 0.6])
def test_running_field_equals_the_splat_of_the_memory_every_step(tmp_path, threshold):
    """Fusion, budget merges, carving and compaction all reach the field through the journal."""
    mapper = make_mapper(
        tmp_path,
        mapper_kwargs={
            "occupancy_threshold": threshold,
            "free_space_carving": True,
            "memory": {"cell_budget": 1, "cell_size": 0.16},
        },
    )
    mapper.reset(SCENE)
    changed_total = 0
    for step in range(6):
        mapper.update(make_frames(step % 3))  # steps 3-5 revisit the poses of 0-2: fusion and carving
        fields, labels = _from_scratch(mapper)
        assert_sums_close(mapper.field.fields, fields)
        assert_labels_match(mapper, fields, labels)
        np.testing.assert_array_equal(mapper.field.mean_counts, _mean_histogram(mapper))
        changed_total += mapper.field.last_changed.size
    occupied = (labels > 0).sum()
    assert 0 < occupied < SCENE.num_voxels and changed_total >= occupied
    probs = mapper.occupancy()
    np.testing.assert_allclose(probs.sum(-1), 1.0, atol=1e-5)
    expected = labels_from_probabilities(torch.from_numpy(probs), threshold).numpy()
    np.testing.assert_array_equal(mapper.labels(), expected)


def test_a_smaller_cut_off_keeps_fewer_pairs_and_still_equals_its_splat(tmp_path):
    """``splat_radius_sigmas`` sets the mapper's cut-off: the running field is the splat with that cut-off."""
    mappers = [make_mapper(tmp_path, mapper_kwargs={"splat_radius_sigmas": m}) for m in (None, 2.0)]
    pairs = []
    for mapper in mappers:
        mapper.reset(SCENE)
        for step in range(3):
            mapper.update(make_frames(step))
        fields, labels = _from_scratch(mapper)
        assert_sums_close(mapper.field.fields, fields)
        assert_labels_match(mapper, fields, labels)
        pairs.append(int(mapper.field.pair_counts.sum()))
    assert mappers[0].splat.radius_sigmas == 3.0 and mappers[1].splat.radius_sigmas == 2.0
    assert pairs[1] < 0.6 * pairs[0]  # ~(2 / 3)^3 of the pairs
    with pytest.raises(ValueError, match="splat_radius_sigmas"):
        make_mapper(tmp_path, mapper_kwargs={"splat_radius_sigmas": 0.5})


def test_per_step_work_follows_the_changes(tmp_path):
    mapper = make_mapper(tmp_path)
    mapper.reset(SCENE)
    mapper.update(make_frames(0))
    first = mapper.field.last_pairs
    before = mapper.labels()
    mapper.memory.take_changes()  # nothing changed since the update
    mapper.field.update(*mapper.memory.take_changes())
    assert first > 0 and mapper.field.last_pairs == 0 and mapper.field.last_changed.size == 0
    np.testing.assert_array_equal(mapper.field.labels.reshape(SCENE.shape), before)


def test_incremental_and_reference_modes_differ_only_by_the_cut_off(tmp_path):
    fast = make_mapper(tmp_path)
    slow = make_mapper(tmp_path, mapper_kwargs={"occupancy_field": "splat"})
    assert fast.memory._store.track_changes and not slow.memory._store.track_changes
    for m in (fast, slow):
        m.reset(SCENE)
        for step in range(3):
            m.update(make_frames(step))
    torch.testing.assert_close(fast.memory.gaussians.means, slow.memory.gaussians.means)
    a, b = fast.labels(), slow.labels()
    occupied = max((b > 0).sum(), 1)
    assert 0 < (a != b).sum() <= 0.05 * occupied  # the cube keeps the pairs beyond m sigma too
    free_fast, free_slow = fast.occupancy()[..., 0], slow.occupancy()[..., 0]
    assert (free_fast >= free_slow - 1e-5).all()  # fewer pairs: never more occupied
    np.testing.assert_array_equal(fast.observed(), slow.observed())


@pytest.mark.parametrize("mode", ["incremental", "splat"])
def test_columns_are_the_projection_of_the_3d_queries(tmp_path, mode):
    mapper = make_mapper(tmp_path, mapper_kwargs={"occupancy_field": mode, "occupancy_threshold": 0.6})
    with pytest.raises(RuntimeError, match="reset"):
        mapper.columns(slice(0, 4))
    mapper.reset(SCENE)
    band = slice(3, 11)
    for step in range(3):
        mapper.update(make_frames(step))
        occupied, observed = mapper.columns(band)
        np.testing.assert_array_equal(occupied, np.any(mapper.labels()[:, :, band] > 0, axis=2))
        np.testing.assert_array_equal(observed, np.any(mapper.observed(), axis=2))
    assert 0 < occupied.sum() < occupied.size and 0 < observed.sum() < observed.size
    with pytest.raises(ValueError, match="step 1"):
        mapper.columns(slice(0, 8, 2))
    empty, _ = mapper.columns(slice(6, 6))
    assert not empty.any()
    mapper.reset(SCENE)
    occupied, observed = mapper.columns(band)
    assert not occupied.any() and not observed.any()


def test_queries_are_cached_until_the_memory_changes(tmp_path):
    mapper = make_mapper(tmp_path)
    mapper.reset(SCENE)
    mapper.update(make_frames(0))
    calls = {"field": 0}
    probabilities = mapper.field.probabilities

    def counting() -> torch.Tensor:
        calls["field"] += 1
        return probabilities()

    mapper.field.probabilities = counting
    first = mapper.labels()
    first[:] = 99  # callers get copies: the cache is not changed through them
    assert (mapper.labels() != 99).any()
    mapper.occupancy()
    mapper.occupancy()[:] = 0.0
    assert mapper.occupancy()[..., 0].min() >= 0.0 and mapper.occupancy().sum() > 0
    occ, obs = mapper.columns(slice(2, 8))
    occ[:], obs[:] = True, True
    occ2, obs2 = mapper.columns(slice(2, 8))
    assert not occ2.all() and not obs2.all()
    assert calls["field"] == 1
    mapper.update(make_frames(1))
    mapper.occupancy()
    assert calls["field"] == 2


def test_resync_after_changing_the_memory_by_hand(tmp_path):
    mapper = make_mapper(tmp_path)
    mapper.reset(SCENE)
    mapper.update(make_frames(0))
    mapper.memory.drop(torch.arange(len(mapper.memory)) % 2 == 0)
    mapper.resync()
    fields, labels = _from_scratch(mapper)
    assert_sums_close(mapper.field.fields, fields)
    assert_labels_match(mapper, fields, labels)
    mapper.update(make_frames(1))  # and the journal goes on from there
    assert_sums_close(mapper.field.fields, _from_scratch(mapper)[0])


def test_a_local_region_is_splatted_with_the_same_cut_off(tmp_path):
    mapper = make_mapper(tmp_path)
    mapper.reset(SCENE)
    mapper.update(make_frames(0))
    region = SCENE.crop(np.array([4, 4, 2]), np.array([14, 12, 10]))
    np.testing.assert_array_equal(mapper.labels(region), mapper.labels()[4:14, 4:12, 2:10])
    np.testing.assert_allclose(mapper.occupancy(region), mapper.occupancy()[4:14, 4:12, 2:10], atol=1e-5)


def test_the_per_ray_budget_merges_each_rays_anchors(tmp_path):
    full = make_mapper(tmp_path, prune_tau=0.0, mapper_kwargs={"cull_outside_grid": False})
    budget = make_mapper(
        tmp_path, prune_tau=0.0, mapper_kwargs={"anchors_per_ray": 4, "cull_outside_grid": False}
    )
    k = full.model.config.num_anchors
    fed: dict[int, int] = {}
    for m in (full, budget):
        update = m.memory.update
        m.memory.update = lambda g, m=m, update=update: (fed.__setitem__(id(m), len(g)), update(g))[1]
        m.reset(SCENE)
        m.update(make_frames(0, cameras=1))
    rays = (32 // 4) ** 2  # a 32 px frame has 8 x 8 rays
    assert k == 16 and fed == {id(full): rays * 16, id(budget): rays * 4}
    assert_sums_close(budget.field.fields, _from_scratch(budget)[0])
    assert (budget.labels() > 0).any()
    with pytest.raises(ValueError, match="divide"):
        make_mapper(tmp_path, prune_tau=0.0, mapper_kwargs={"anchors_per_ray": 3})
    with pytest.raises(ValueError, match="anchors_per_ray"):
        make_mapper(tmp_path, mapper_kwargs={"anchors_per_ray": 0})


def test_a_pruning_model_under_the_budget_is_pruned_then_merged(tmp_path):
    """The model's pruning would break the rays' runs: the mapper prunes inside the merge instead."""
    from perception.memory.fusion import merge_consecutive

    kwargs = {"cull_outside_grid": False}
    fed: dict[str, object] = {}

    def run(name: str, mapper) -> None:
        update = mapper.memory.update
        mapper.memory.update = lambda g: (fed.__setitem__(name, g), update(g))[1]
        mapper.reset(SCENE)
        mapper.update(make_frames(0, cameras=1))

    run("full", make_mapper(tmp_path, prune_tau=0.0, mapper_kwargs=kwargs))
    full = fed["full"]
    tau = float(full.opacities.quantile(0.6))  # prunes some Gaussians of most rays, all of some runs
    pruned = make_mapper(tmp_path, prune_tau=tau, mapper_kwargs={**kwargs, "anchors_per_ray": 4})
    assert pruned.model.config.prune_tau == 0.0  # the model itself runs unpruned
    run("pruned", pruned)
    keep = full.opacities >= tau
    expected = merge_consecutive(full, 4, keep)
    got = fed["pruned"]
    runs_kept = int(keep.view(-1, 4).any(dim=1).sum())
    assert 0 < runs_kept < len(full) // 4 and len(got) == runs_kept == len(expected)
    torch.testing.assert_close(got.means, expected.means)
    torch.testing.assert_close(got.covariances(), expected.covariances())
    torch.testing.assert_close(got.opacities, expected.opacities)
    assert_sums_close(pruned.field.fields, _from_scratch(pruned)[0])


def test_the_mappers_memory_is_bounded_per_observed_voxel(tmp_path):
    """The budget cells are the scene grid's voxels: at most cell_budget Gaussians per voxel holding a mean."""
    budget = 2
    mapper = make_mapper(tmp_path, mapper_kwargs={"memory": {"cell_budget": budget, "cell_size": 0.16}})
    mapper.reset(SCENE)  # SCENE has 0.16 m voxels
    for step in range(4):
        mapper.update(make_frames(step))
    counts = mapper.field.mean_counts
    assert 1 <= counts.max() <= budget
    assert len(mapper.memory) <= budget * int(mapper.observed().sum())


def test_culling_drops_only_gaussians_that_put_nothing_on_the_scene_grid(tmp_path):
    """With fusion out of the way (a tiny merge radius), culling changes nothing on the scene grid."""
    kept, full = (
        make_mapper(tmp_path, mapper_kwargs={"cull_outside_grid": cull, "memory": {"merge_radius": 1e-6}})
        for cull in (True, False)
    )
    for m in (kept, full):
        m.reset(SCENE)
        for step in range(3):
            m.update(make_frames(step))
    config = kept.model.config.splat
    assert len(kept.memory) < len(full.memory)  # the random model puts Gaussians outside the grid
    assert bool(reaches_grid(kept.memory.gaussians, SCENE, config, 1).all())
    assert_sums_close(kept.field.fields, full.field.fields.double())
    np.testing.assert_array_equal(kept.labels(), full.labels())


def test_a_voxel_no_gaussian_reaches_any_more_is_exactly_empty(tmp_path):
    """The pair count is exact in float32: emptied voxels keep no residue of the float32 sums."""
    mapper = make_mapper(tmp_path)
    mapper.reset(SCENE)
    for step in range(3):
        mapper.update(make_frames(step))
    counts = mapper.field.pair_counts
    assert counts.max() > 1 and torch.equal(counts, counts.round())  # integers, several per voxel
    reached = counts > 0
    half = torch.arange(len(mapper.memory)) % 2 == 0
    mapper.memory.drop(half)
    mapper.field.update(*mapper.memory.take_changes())
    assert_sums_close(mapper.field.fields, _from_scratch(mapper)[0])
    mapper.memory.drop(torch.ones(len(mapper.memory), dtype=torch.bool))
    mapper.field.update(*mapper.memory.take_changes())
    assert bool(reached.any()) and not bool(mapper.field.fields.any()) and not bool(counts.any())
    assert not mapper.field.labels.any()
