"""Contingency tables of two labelings and the adjusted Rand index (Hubert & Arabie 1985).

One pair of labelings per call; batch over chains with ``vmap``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def contingency(a, b, na: int, nb: int):
    """[na, nb] table n_ij = #{t : a_t = i, b_t = j} for integer labelings a, b [N]."""
    return jax.nn.one_hot(a, na, dtype=jnp.float32).T @ jax.nn.one_hot(b, nb, dtype=jnp.float32)


def _pairs(n):
    return n * (n - 1.0) / 2.0


def adjusted_rand_index(table):
    """ARI from a contingency table; 1 when both labelings are the same single cluster
    (or every item is its own cluster in both), where the index is 0/0."""
    table = jnp.asarray(table, jnp.float32)
    index = jnp.sum(_pairs(table))
    rows = jnp.sum(_pairs(table.sum(1)))
    cols = jnp.sum(_pairs(table.sum(0)))
    total = _pairs(table.sum())
    expected = rows * cols / jnp.maximum(total, 1.0)
    maximum = 0.5 * (rows + cols)
    denom = maximum - expected
    return jnp.where(denom == 0, 1.0, (index - expected) / jnp.where(denom == 0, 1.0, denom))


def ari(a, b, na: int, nb: int):
    """Adjusted Rand index between labelings a (values < na) and b (values < nb)."""
    return adjusted_rand_index(contingency(a, b, na, nb))
