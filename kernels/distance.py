"""Exact Euclidean distance transform of a boolean mask (Meijster, Roerdink & Hesselink 2000).

Separable: a column pass gives each cell's distance to the nearest site in its column, then a
row pass takes the lower envelope of the parabolas ``(x - i)^2 + g(i)^2``. The envelope is the
same one Felzenszwalb–Huttenlocher build, but Meijster's separator is an integer floor
division, so every quantity is an exact int32: float32 intersections (FH) lose exactness once
squared distances pass 2^24, i.e. on maps larger than about 2000 cells a side.

Written in JAX rather than numpy because the row pass is inherently sequential along a row:
numpy would need a Python loop per cell (seconds on a 600×600 map), whereas here it is one
``lax.scan`` along the row, vmapped over all rows, and it runs on the accelerator too.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax


def _column_pass(sites: jnp.ndarray, far: int) -> jnp.ndarray:
    """Distance (cells) along each column to the nearest site; ``far`` where a column has none."""
    h = sites.shape[0]
    r = jnp.arange(h, dtype=jnp.int32)[:, None]
    last_above = lax.cummax(jnp.where(sites, r, -far), axis=0)
    next_below = lax.cummin(jnp.where(sites, r, h + far), axis=0, reverse=True)
    return jnp.minimum(jnp.minimum(r - last_above, next_below - r), far)


def _row_pass(g: jnp.ndarray) -> jnp.ndarray:
    """Squared distances along one row from column distances ``g [W]`` (lower envelope)."""
    m = g.shape[0]
    g2 = g * g

    def f(x, i):
        return (x - i) ** 2 + g2[i]

    def sep(i, u):
        # Abscissa from which parabola u lies below parabola i (i < u), rounded down.
        return (u * u - i * i + g2[u] - g2[i]) // (2 * (u - i))

    def push(carry, u):
        q, s, t = carry

        def dominated(q):
            qc = jnp.maximum(q, 0)
            return (q >= 0) & (f(t[qc], s[qc]) > f(t[qc], u))

        q = lax.while_loop(dominated, lambda q: q - 1, q)
        qc = jnp.maximum(q, 0)
        w = 1 + sep(s[qc], u)
        empty = q < 0
        grow = (~empty) & (w < m)
        slot = jnp.where(empty, 0, jnp.where(grow, q + 1, m))  # m: out of bounds, dropped
        s = s.at[slot].set(u, mode="drop")
        t = t.at[slot].set(jnp.where(empty, 0, w), mode="drop")
        q = jnp.where(empty, 0, jnp.where(grow, q + 1, q))
        return (q, s, t), None

    zeros = jnp.zeros(m, jnp.int32)
    (q, s, t), _ = lax.scan(push, (jnp.int32(0), zeros, zeros), jnp.arange(1, m, dtype=jnp.int32))

    def read(q, u):
        d = f(u, s[q])
        return jnp.where(u == t[q], q - 1, q), d

    _, d = lax.scan(read, q, jnp.arange(m, dtype=jnp.int32), reverse=True)
    return d


@jax.jit
def squared_edt(sites: jnp.ndarray) -> jnp.ndarray:
    """Exact squared Euclidean distance (cells², int32 [H, W]) to the nearest True cell.

    A mask with no True cell gives at least ``(H + W)^2`` everywhere: farther than any real
    distance, and finite.
    """
    sites = jnp.asarray(sites, bool)
    h, w = sites.shape
    g = _column_pass(sites, h + w)
    return jax.vmap(_row_pass)(g)


@jax.jit
def edt(sites: jnp.ndarray) -> jnp.ndarray:
    """Exact Euclidean distance (cells, float32 [H, W]) to the nearest True cell."""
    return jnp.sqrt(squared_edt(sites).astype(jnp.float32))
