"""Batched Levenshtein distance over padded integer sequences."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def levenshtein(a, a_len, b, b_len):
    """Edit distance (unit substitution, insertion, deletion) between ``a[:a_len]`` and ``b[:b_len]``.

    Args:
      a: [La] int tokens, padded beyond ``a_len``; b: [Lb] likewise.
    Returns:
      [] int32 distance. Batch with ``jax.vmap``.
    """
    a = jnp.asarray(a, jnp.int32)
    b = jnp.asarray(b, jnp.int32)
    lb = b.shape[0]
    j = jnp.arange(lb + 1, dtype=jnp.int32)

    def _row(carry, inputs):
        prev, result = carry
        i, token = inputs
        cost = (b != token).astype(jnp.int32)
        # T[j]: best reaching (i, j) by a step from row i-1; the insertions along row i are a
        # running minimum of T[k] + (j - k), so the row needs no sequential loop over j.
        t = jnp.concatenate([i[None] + 1, jnp.minimum(prev[1:] + 1, prev[:-1] + cost)])
        row = jax.lax.cummin(t - j) + j
        result = jnp.where(i + 1 == a_len, row[b_len], result)
        return (row, result), None

    rows = jnp.arange(a.shape[0], dtype=jnp.int32)
    (_, result), _ = jax.lax.scan(_row, (j, jnp.asarray(b_len, jnp.int32)), (rows, a))
    return result


levenshtein_batch = jax.jit(jax.vmap(levenshtein))
"""[B] distances for [B, La], [B], [B, Lb], [B] inputs."""
