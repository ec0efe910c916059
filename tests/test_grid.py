"""Exact distance transform, the distance field and uniform free-space sampling."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import ndimage, stats

from kernels.distance import edt, squared_edt
from spcoa_jax.robot.grid import (
    distance_field,
    free_cells,
    free_mask,
    make_grid,
    sample_free_poses,
    world_to_cell,
)


def brute_squared_edt(mask):
    sites = np.argwhere(mask)
    h, w = mask.shape
    if len(sites) == 0:
        return None
    cells = np.stack(np.meshgrid(np.arange(h), np.arange(w), indexing="ij"), -1).reshape(-1, 1, 2)
    return ((cells - sites[None]) ** 2).sum(-1).min(1).reshape(h, w)


@pytest.mark.parametrize("shape", [(1, 1), (1, 13), (11, 1), (23, 31)])
def test_squared_edt_equals_brute_force(shape):
    rng = np.random.default_rng(shape[0] * 100 + shape[1])
    for density in (0.0, 0.005, 0.1, 0.3, 0.9, 1.0):  # one compile per shape
        mask = rng.random(shape) < density
        mask.flat[rng.integers(mask.size)] = True  # at least one site
        got = np.asarray(squared_edt(mask))
        assert got.dtype == np.int32
        np.testing.assert_array_equal(got, brute_squared_edt(mask))
        np.testing.assert_allclose(np.asarray(edt(mask)), np.sqrt(got), rtol=1e-6)


def test_squared_edt_adversarial_ties_and_far_sites():
    """Sites only at the corners and on one edge: long parabola chains, many exact ties."""
    mask = np.zeros((37, 64), bool)
    mask[0, 0] = mask[-1, -1] = mask[0, -1] = True
    mask[-1, ::7] = True
    np.testing.assert_array_equal(np.asarray(squared_edt(mask)), brute_squared_edt(mask))


def test_squared_edt_without_sites_is_large_and_finite():
    d = np.asarray(squared_edt(np.zeros((5, 8), bool)))
    assert (d >= (5 + 8) ** 2).all() and np.isfinite(edt(np.zeros((5, 8), bool))).all()


def test_squared_edt_large_map_matches_scipy():
    """A 700 x 900 map: squared distances above 2^19 stay exact (int32 separators)."""
    rng = np.random.default_rng(11)
    mask = rng.random((700, 900)) < 2e-5
    mask[0, 0] = True
    expected = np.rint(ndimage.distance_transform_edt(~mask) ** 2).astype(np.int64)
    np.testing.assert_array_equal(np.asarray(squared_edt(mask)), expected)


def test_distance_field_metres_threshold_unknown_and_cap():
    occ = np.zeros((30, 40), np.float32)
    occ[10, 5] = 1.0      # occupied
    occ[20, 30] = 0.6     # below the occupied threshold: not an obstacle
    unknown = np.zeros(occ.shape, bool)
    unknown[25:, :] = True  # unknown cells never count as obstacles
    occ[27, 35] = 1.0     # ... even with high occupancy
    grid = make_grid(occ, 0.05, origin=(1.0, -2.0, 0.0), unknown=unknown)
    sites = np.zeros(occ.shape, bool)
    sites[10, 5] = True
    exact = ndimage.distance_transform_edt(~sites) * 0.05
    np.testing.assert_allclose(np.asarray(distance_field(grid, max_dist=None)), exact, atol=1e-5)
    capped = np.asarray(distance_field(grid, max_dist=0.5))
    np.testing.assert_allclose(capped, np.minimum(exact, 0.5), atol=1e-5)
    assert capped.dtype == np.float32
    # A lower threshold turns the 0.6 cell into an obstacle.
    sites[20, 30] = True
    exact2 = ndimage.distance_transform_edt(~sites) * 0.05
    np.testing.assert_allclose(np.asarray(distance_field(grid, 0.5, None)), exact2, atol=1e-5)


def test_distance_field_runs_under_jit():
    occ = np.zeros((12, 12), np.float32)
    occ[0] = 1.0
    grid = make_grid(occ, 0.1)
    d = jax.jit(distance_field)(grid)
    np.testing.assert_allclose(np.asarray(d)[:, 3], np.arange(12) * 0.1, atol=1e-6)


@pytest.fixture(scope="module")
def two_rooms():
    """Free cells in two regions of 48 and 144 cells; the rest occupied, unknown or grey."""
    occ = np.ones((20, 30), np.float32)
    occ[2:8, 2:10] = 0.0      # region A: 6 x 8 = 48 cells
    occ[10:19, 12:28] = 0.0   # region B: 9 x 16 = 144 cells
    occ[10:19, 0:10] = 0.5    # grey, known: not free
    unknown = np.zeros(occ.shape, bool)
    unknown[0:2, 12:28] = True
    occ[0:2, 12:28] = 0.0     # unknown cells are never free, whatever their occupancy
    return make_grid(occ, 0.1, origin=(-1.0, 3.0, 0.0), unknown=unknown)


def test_free_cells_lists_the_free_mask(two_rooms):
    cells = free_cells(two_rooms)
    assert cells.shape == (48 + 144, 2) and cells.dtype == np.int32
    mask = np.zeros(two_rooms.shape, bool)
    mask[cells[:, 0], cells[:, 1]] = True
    np.testing.assert_array_equal(mask, np.asarray(free_mask(two_rooms)))


def test_sample_free_poses_uniform_over_free_area(two_rooms):
    n = 40_000
    poses = np.asarray(jax.jit(sample_free_poses, static_argnums=2)(
        jax.random.key(0), two_rooms, n))
    assert poses.shape == (n, 3) and poses.dtype == np.float32
    rc = np.asarray(world_to_cell(two_rooms, jnp.asarray(poses[:, :2])))
    assert np.asarray(free_mask(two_rooms))[rc[:, 0], rc[:, 1]].all()
    # Region frequency against area: binomial, 5 sigma (deterministic key; never flaky).
    in_a = rc[:, 0] < 9
    p = 48 / 192
    assert abs(in_a.mean() - p) < 5 * np.sqrt(p * (1 - p) / n)
    # Every free cell is drawn: chi-square over the 192 cells (p-value far from 0).
    counts = np.zeros(two_rooms.shape, int)
    np.add.at(counts, (rc[:, 0], rc[:, 1]), 1)
    observed = counts[np.asarray(free_mask(two_rooms))]
    assert stats.chisquare(observed).pvalue > 1e-4
    # Inside the cell and in yaw: uniform (Kolmogorov-Smirnov).
    frac = (poses[:, :2] - np.asarray(two_rooms.origin[:2])) / 0.1 - rc[:, ::-1]
    for column in frac.T:
        assert stats.kstest(column, "uniform").pvalue > 1e-4
    pi = np.float32(np.pi)  # the float32 range [-pi, pi)
    assert (poses[:, 2] >= -pi).all() and (poses[:, 2] < pi).all()
    assert stats.kstest(poses[:, 2], "uniform", args=(-np.pi, 2 * np.pi)).pvalue > 1e-4


def test_sample_free_poses_keys_differ(two_rooms):
    a, b = (np.asarray(sample_free_poses(jax.random.key(k), two_rooms, 16)) for k in (1, 2))
    c = np.asarray(sample_free_poses(jax.random.key(1), two_rooms, 16))
    np.testing.assert_array_equal(a, c)
    assert not np.allclose(a, b)


def test_sample_free_poses_single_free_cell():
    occ = np.ones((4, 5), np.float32)
    occ[3, 4] = 0.0
    grid = make_grid(occ, 0.5)
    xy = np.asarray(sample_free_poses(jax.random.key(3), grid, 64))[:, :2]
    assert (xy[:, 0] > 2.0).all() and (xy[:, 0] < 2.5).all()
    assert (xy[:, 1] > 1.5).all() and (xy[:, 1] < 2.0).all()


def test_brute_force_oracle_is_itself_right():
    """The oracle agrees with a direct double loop on a tiny case."""
    mask = np.zeros((3, 4), bool)
    mask[1, 2] = True
    loop = np.array([[min((r - a) ** 2 + (c - b) ** 2 for a, b in zip(*np.nonzero(mask)))
                      for c in range(4)] for r in range(3)])
    np.testing.assert_array_equal(brute_squared_edt(mask), loop)
    assert list(itertools.chain.from_iterable(loop)) == [5, 2, 1, 2, 4, 1, 0, 1, 5, 2, 1, 2]
