"""The ellipsoid cut-off splat (the mapper's fast op) against its slow reference and the cube splat."""

from __future__ import annotations

import math

import pytest
import torch

from perception.gaussians import Gaussians
from perception.splatting import SplatConfig, splat_fields
from perception.splatting.dense import dense_fields
from perception.splatting.ellipsoid import (
    accumulate_ellipsoid_fields,
    ellipsoid_fields,
    ellipsoid_fields_reference,
    reaches_grid,
)
from perception.splatting.fields import NUM_FIELD_CHANNELS, TorchGrid
from tests.perception.splatting.test_splat import gaussians_in, small_grid

# float32 kernel exponents against a float64 reference: ~1e-6 relative on each pair's value
TOL = {"rtol": 1e-5, "atol": 1e-6}


@pytest.mark.parametrize("geometry", ["kernel", "opacity_geometry", "opacity_gate"])
@pytest.mark.parametrize("yaw", [0.0, 0.3])
def test_matches_the_reference_including_the_grid_border(geometry, yaw):
    grid = small_grid(yaw=yaw)
    config = SplatConfig(**({geometry: True} if geometry != "kernel" else {}))
    g = gaussians_in(grid, 60, seed=3, dtype=torch.float32)  # many reach past the border
    fast = ellipsoid_fields(g, grid, config)
    ref = ellipsoid_fields_reference(g, grid, config)
    assert fast.dtype == torch.float64 and fast.shape == (grid.num_voxels, NUM_FIELD_CHANNELS)
    assert (ref[:, 0] < -1e-3).sum() > 50  # the case is not empty
    torch.testing.assert_close(fast, ref, **TOL)


def test_large_and_flat_gaussians_and_another_sigma_cut():
    grid = small_grid(yaw=0.1)
    config = SplatConfig(radius_sigmas=2.0)
    g = gaussians_in(grid, 40, seed=8, dtype=torch.float32, scale=(0.01, 0.3))
    torch.testing.assert_close(
        ellipsoid_fields(g, grid, config), ellipsoid_fields_reference(g, grid, config), **TOL
    )


def test_subtracting_what_was_added_leaves_the_rest():
    grid = small_grid()
    config = SplatConfig()
    a = gaussians_in(grid, 50, seed=1, dtype=torch.float32)
    b = gaussians_in(grid, 30, seed=2, dtype=torch.float32)
    out = torch.zeros(grid.num_voxels, NUM_FIELD_CHANNELS, dtype=torch.float64)
    touched = torch.zeros(grid.num_voxels, dtype=torch.bool)
    pairs = accumulate_ellipsoid_fields(Gaussians.cat([a, b]), grid, config, out, touched=touched)
    accumulate_ellipsoid_fields(b, grid, config, out, sign=-1.0)
    torch.testing.assert_close(out, ellipsoid_fields(a, grid, config), rtol=0.0, atol=1e-12)
    assert (
        pairs > 0
        and touched.sum() == (ellipsoid_fields(Gaussians.cat([a, b]), grid, config) != 0).any(-1).sum()
    )


def test_the_cut_off_error_is_bounded_as_stated():
    """Against the dense field (no cut-off) each Gaussian's dropped part is below exp(-m^2 / 2)."""
    grid = small_grid(shape=(8, 8, 8))
    config = SplatConfig()
    g = gaussians_in(grid, 12, seed=5, dtype=torch.float64)
    points = TorchGrid.from_spec(grid, g.device, torch.float64).centers().reshape(-1, 3)
    dense = dense_fields(g, points, grid.voxel_size, config)
    ell = ellipsoid_fields(Gaussians(*(t.float() for t in g.tensors())), grid, config)
    bound_per_gaussian = -math.log1p(-math.exp(-0.5 * config.radius_sigmas**2))
    assert (ell[:, 0] - dense[:, 0]).abs().max() <= len(g) * bound_per_gaussian
    assert (ell[:, 0] - dense[:, 0]).min() >= -1e-6  # only dropped terms: L can only be less negative
    cube = splat_fields(Gaussians(*(t.float() for t in g.tensors())), grid, config).double()
    assert (ell[:, 0] - cube[:, 0]).min() >= -1e-5  # the cube keeps a superset of the pairs


def test_gaussians_off_the_grid_add_nothing():
    grid = small_grid()
    g = gaussians_in(grid, 10, seed=4, dtype=torch.float32)
    far = Gaussians(g.means + 50.0, g.scales, g.rotations, g.opacities, g.semantics)
    out = torch.zeros(grid.num_voxels, NUM_FIELD_CHANNELS, dtype=torch.float64)
    assert accumulate_ellipsoid_fields(far, grid, SplatConfig(), out) == 0
    assert not out.any()


@pytest.mark.parametrize("margin", [0, 1])
def test_reaches_grid_never_drops_a_gaussian_that_puts_a_pair_on_the_grid(margin):
    grid = small_grid(yaw=0.2)
    config = SplatConfig()
    g = gaussians_in(grid, 300, seed=5, dtype=torch.float32, scale=(0.02, 0.2))
    centre = g.means.mean(0)
    g = Gaussians(centre + 3.0 * (g.means - centre), g.scales, g.rotations, g.opacities, g.semantics)
    reach = reaches_grid(g, grid, config, margin)
    out = torch.zeros(grid.num_voxels, NUM_FIELD_CHANNELS, dtype=torch.float64)
    pairs = torch.tensor([accumulate_ellipsoid_fields(g[i], grid, config, out) for i in range(len(g))])
    _, inside = grid.world_to_index(g.means.double().numpy())
    inside = torch.from_numpy(inside)
    assert reach.dtype == torch.bool and reach.shape == (len(g),)
    assert int((~reach).sum()) > 30  # many boxes miss the grid
    assert int((reach & ~inside).sum()) > 5  # means outside whose boxes still reach in are kept
    assert not bool((pairs[~reach] > 0).any())  # what is dropped put nothing on the grid
    assert bool((reach >= reaches_grid(g, grid, config, 0)).all())  # a margin only adds


def test_the_running_sums_must_be_the_grids_float64_field():
    grid = small_grid()
    g = gaussians_in(grid, 3, seed=0, dtype=torch.float32)
    for bad in (
        torch.zeros(grid.num_voxels, NUM_FIELD_CHANNELS),  # float32
        torch.zeros(grid.num_voxels - 1, NUM_FIELD_CHANNELS, dtype=torch.float64),
    ):
        with pytest.raises(ValueError, match="float64"):
            accumulate_ellipsoid_fields(g, grid, SplatConfig(), bad)
