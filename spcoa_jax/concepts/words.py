"""Word selection by mutual information with place (the authors' criterion, as an option).

Phrase words (desu, dayo, koko, ...) occur at every place, so they carry no information about
position; under the paper's hyper-parameters their counts outweigh the place names and the
posterior prefers concepts that cluster by phrase template. Weighting each word's counts by
the share of the position-cluster entropy it explains keeps place names and mutes phrases.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _entropy(p, axis):
    return -jnp.sum(jnp.where(p > 0, p * jnp.log(jnp.where(p > 0, p, 1.0)), 0.0), axis=axis)


def mi_word_weights(O, i, K: int):
    """[V] weight of each word: I(k; w) / H(k) = 1 - H(k | w) / H(k) for position clusters i [N].

    1 for a word heard at one cluster only, 0 for a word spread like the data; a word never
    heard, or data in a single cluster (no positional information), gets weight 1.
    """
    oi = jax.nn.one_hot(i, K, dtype=jnp.float32)
    h_k = _entropy(oi.mean(0), axis=0)
    n_kv = oi.T @ O
    p_k_given_v = n_kv / jnp.maximum(n_kv.sum(0, keepdims=True), 1e-30)
    h_k_given_v = _entropy(p_k_given_v, axis=0)
    heard = n_kv.sum(0) > 0
    w = jnp.clip(1.0 - h_k_given_v / jnp.where(h_k > 0, h_k, 1.0), 0.0, 1.0)
    return jnp.where(heard & (h_k > 0), w, 1.0)
