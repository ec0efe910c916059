"""Ray casting on an occupancy grid: sphere tracing through open space, exact cell stepping
near obstacles.

Far from obstacles a ray jumps by a safe lower bound on the distance to the nearest occupied
cell (read from a distance field), so open space costs a few steps. Near obstacles it moves to
the next cell boundary it crosses (Amanatides–Woo), so every cell along the ray is visited and
a hit is found at the exact entry point of the first occupied cell — no ray slips through a
corner, however grazing.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def cell_lookup(table: jnp.ndarray, origin_xy: jnp.ndarray, inv_res: jnp.ndarray,
                xy: jnp.ndarray) -> jnp.ndarray:
    """``table`` at the cells holding world points ``xy[..., 2]``.

    ``table`` carries a one-cell border ([H+2, W+2]) whose value stands for "outside the map";
    points off the grid clip into that border, so no mask is needed in the hot loop.
    """
    h, w = table.shape
    col = jnp.floor((xy[..., 0] - origin_xy[0]) * inv_res).astype(jnp.int32) + 1
    row = jnp.floor((xy[..., 1] - origin_xy[1]) * inv_res).astype(jnp.int32) + 1
    col = jnp.clip(col, 0, w - 1)
    row = jnp.clip(row, 0, h - 1)
    return table.reshape(-1)[row * w + col]


def pad_table(values: jnp.ndarray, outside) -> jnp.ndarray:
    """Add the one-cell "outside the map" border that :func:`cell_lookup` expects."""
    return jnp.pad(jnp.asarray(values), 1, constant_values=outside)


def _to_boundary(p_cells: jnp.ndarray, direction: jnp.ndarray) -> jnp.ndarray:
    """Distance in cells along ``direction`` from ``p_cells`` (grid-relative, in cell units) to
    the next cell boundary. Computed against the same ``floor`` that names the current cell, so
    it is never negative, whatever the rounding."""
    cell = jnp.floor(p_cells)
    ahead = jnp.where(direction > 0, cell + 1 - p_cells, p_cells - cell)
    speed = jnp.abs(direction)
    return jnp.min(jnp.where(speed > 0, ahead / jnp.where(speed > 0, speed, 1.0), jnp.inf), axis=-1)


def cast_rays(dist_table: jnp.ndarray, origin_xy: jnp.ndarray, resolution: jnp.ndarray,
              starts: jnp.ndarray, directions: jnp.ndarray, max_range) -> jnp.ndarray:
    """Distance along each ray to the first occupied cell, capped at ``max_range``.

    Args:
      dist_table: [H+2, W+2] metres from each cell centre to the nearest occupied cell centre
        (0 inside obstacles), padded with :func:`pad_table`; the border value sets how the world
        outside the map behaves (0 = solid, a large value = open).
      origin_xy: [2] world position of the lower-left corner of cell [0, 0].
      resolution: [] metres per cell.
      starts: [..., 2] ray origins; directions: [..., 2] unit vectors (same leading shape).
      max_range: [] or broadcastable to the leading shape.
    Returns:
      [...] ranges in metres.
    """
    inv_res = 1.0 / resolution
    # A point anywhere in its cell is at least d - sqrt(2)*res from the nearest obstacle's edge
    # (d is centre to centre), so a jump of d - 1.5*res never passes over an obstacle.
    slack = 1.5 * resolution
    # Stepping just past a boundary lands in the next cell despite float32 rounding.
    nudge = 1e-3 * resolution
    rel_starts = starts - origin_xy
    max_range = jnp.broadcast_to(jnp.asarray(max_range, jnp.float32), starts.shape[:-1])

    def distance_at(t):
        return cell_lookup(dist_table, jnp.zeros(2), inv_res, rel_starts + t[..., None] * directions)

    def active(t, d):
        return (d > 0) & (t < max_range)

    def cond(carry):
        return jnp.any(active(*carry))

    def body(carry):
        t, d = carry
        p_cells = (rel_starts + t[..., None] * directions) * inv_res
        cell_step = _to_boundary(p_cells, directions) * resolution + nudge
        step = jnp.where(d > 2 * slack, d - slack, cell_step)
        t_next = jnp.where(active(t, d), t + step, t)
        return t_next, distance_at(t_next)

    t0 = jnp.zeros(starts.shape[:-1], jnp.float32)
    t, _ = jax.lax.while_loop(cond, body, (t0, distance_at(t0)))
    return jnp.minimum(t, max_range)
