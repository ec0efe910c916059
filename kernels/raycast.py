"""Ray casting on an occupancy grid by sphere tracing a distance field.

A ray advances by a safe lower bound on the distance to the nearest obstacle, never less than
half a cell, so open space is crossed in a few steps while hits stay accurate to the grid; the
loop runs until every ray of the batch has hit or passed its maximum range.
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


def cast_rays(dist_table: jnp.ndarray, origin_xy: jnp.ndarray, resolution: jnp.ndarray,
              starts: jnp.ndarray, directions: jnp.ndarray, max_range) -> jnp.ndarray:
    """Distance along each ray to the first occupied cell, capped at ``max_range``.

    Args:
      dist_table: [H+2, W+2] metres to the nearest occupied cell (0 inside obstacles), padded
        with :func:`pad_table`; the border value sets how the world outside the map behaves
        (0 = solid, a large value = open).
      origin_xy: [2] world position of the lower-left corner of cell [0, 0].
      resolution: [] metres per cell.
      starts: [..., 2] ray origins; directions: [..., 2] unit vectors (same leading shape).
      max_range: [] or broadcastable to the leading shape.
    Returns:
      [...] ranges in metres.
    """
    inv_res = 1.0 / resolution
    min_step = 0.5 * resolution
    hit_eps = 0.5 * resolution
    # The table holds centre-to-centre distances; a point anywhere in its cell is at least
    # d - sqrt(2)*res from the nearest obstacle's edge, so stepping by d - 1.5*res never
    # jumps over an obstacle.
    slack = 1.5 * resolution
    max_range = jnp.broadcast_to(jnp.asarray(max_range, jnp.float32), starts.shape[:-1])

    def distance_at(t):
        return cell_lookup(dist_table, origin_xy, inv_res, starts + t[..., None] * directions)

    def active(t, d):
        return (d > hit_eps) & (t < max_range)

    def cond(carry):
        t, d = carry
        return jnp.any(active(t, d))

    def body(carry):
        t, d = carry
        t_next = jnp.where(active(t, d), t + jnp.maximum(d - slack, min_step), t)
        return t_next, distance_at(t_next)

    t0 = jnp.zeros(starts.shape[:-1], jnp.float32)
    t, _ = jax.lax.while_loop(cond, body, (t0, distance_at(t0)))
    return jnp.minimum(t, max_range)
