"""The ray-cast lookup table against exact ray casting."""

import jax.numpy as jnp
import numpy as np
import pytest

from kernels.range_table import range_table
from kernels.raycast import cast_rays
from spcoa_jax.robot.grid import free_mask, make_grid
from spcoa_jax.robot.sensor import ray_caster

RES, HEADINGS, MAX_RANGE = 0.05, 72, 3.0


@pytest.fixture(scope="module")
def room():
    """A 3 m × 2 m room, walls one cell thick, a table and a pillar inside."""
    occ = np.zeros((40, 60), np.float32)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = 1.0
    occ[10:18, 20:34] = 1.0
    occ[28:31, 45:48] = 1.0
    grid = make_grid(occ, RES, origin=(-0.5, -0.25, 0.0))
    caster = ray_caster(grid)
    table = range_table(caster.dist_table, caster.origin_xy, caster.resolution, HEADINGS,
                        MAX_RANGE, dtype=jnp.float32)
    return grid, caster, table


def _exact(caster, xy, heading):
    direction = jnp.stack([jnp.cos(heading), jnp.sin(heading)], -1)
    return np.asarray(cast_rays(caster.dist_table, caster.origin_xy, caster.resolution,
                                jnp.asarray(xy, jnp.float32), direction, MAX_RANGE))


def test_table_entries_are_the_exact_casts_from_cell_centres(room):
    grid, caster, table = room
    rng = np.random.default_rng(0)
    rows, cols = rng.integers(0, 40, 300), rng.integers(0, 60, 300)
    bins = rng.integers(0, HEADINGS, 300)
    centres = np.stack([cols + 0.5, rows + 0.5], -1) * RES + np.asarray(grid.origin[:2])
    heading = jnp.asarray(bins * 2 * np.pi / HEADINGS, jnp.float32)
    got = np.asarray(table.lookup(jnp.asarray(centres, jnp.float32), heading))
    np.testing.assert_allclose(got, _exact(caster, centres, heading), atol=1e-5)
    # headings a full turn apart, or just either side of a bin's centre, read the same entry
    for shift in (2 * np.pi, -2 * np.pi, 0.4 * 2 * np.pi / HEADINGS, -0.4 * 2 * np.pi / HEADINGS):
        np.testing.assert_array_equal(
            np.asarray(table.lookup(jnp.asarray(centres, jnp.float32), heading + shift)), got)


def test_lookup_is_within_the_snapping_bound_of_exact_casts(room):
    """Off the cell centres and bin headings the table's answer is the cast from the snapped
    ray: within half a cell diagonal along the ray plus r·π/K across it wherever the snapped
    and exact rays hit the same face (all but the rays that graze a corner)."""
    grid, caster, table = room
    rng = np.random.default_rng(1)
    free = np.argwhere(np.asarray(free_mask(grid)))
    pick = free[rng.integers(0, len(free), 2000)]
    xy = (pick[:, ::-1] + rng.uniform(0, 1, (2000, 2))) * RES + np.asarray(grid.origin[:2])
    heading = jnp.asarray(rng.uniform(-np.pi, np.pi, 2000), jnp.float32)
    got = np.asarray(table.lookup(jnp.asarray(xy, jnp.float32), heading))
    exact = _exact(caster, xy, heading)
    bound = RES / np.sqrt(2) + exact * np.pi / HEADINGS + RES
    within = np.abs(got - exact) <= bound
    assert within.mean() > 0.95, within.mean()
    assert np.median(np.abs(got - exact)) < RES


def test_masked_cells_read_zero_and_the_rest_match_the_full_table(room):
    grid, caster, table = room
    cells = np.asarray(free_mask(grid))
    part = range_table(caster.dist_table, caster.origin_xy, caster.resolution, HEADINGS,
                       MAX_RANGE, cells=cells, dtype=jnp.float32)
    full, masked = (np.asarray(t.ranges).reshape(40, 60, HEADINGS) for t in (table, part))
    np.testing.assert_array_equal(masked[cells], full[cells])
    assert np.all(masked[~cells] == 0)
    assert np.all(full[~cells] == 0)  # an occupied cell sees its own wall at 0 anyway


def test_float16_storage_keeps_ranges_to_a_millimetre(room):
    _, caster, table = room
    half = range_table(caster.dist_table, caster.origin_xy, caster.resolution, HEADINGS, MAX_RANGE)
    assert half.ranges.dtype == jnp.float16
    np.testing.assert_allclose(np.asarray(half.ranges, np.float32), np.asarray(table.ranges),
                               atol=1e-3)
