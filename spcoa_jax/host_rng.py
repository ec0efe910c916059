"""The numpy generator of host-side sampling (scenario generation, word segmentation), seeded
from an int or from the words of a JAX key, so host draws follow the key discipline too."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def host_rng(key_or_seed) -> np.random.Generator:
    """A numpy generator from an int seed, a JAX key (typed or raw) or an array of uint32
    seed words."""
    if isinstance(key_or_seed, (int, np.integer)):
        return np.random.default_rng(int(key_or_seed))
    key = jnp.asarray(key_or_seed) if not isinstance(key_or_seed, jax.Array) else key_or_seed
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    return np.random.default_rng(np.asarray(key, np.uint32).ravel().tolist())
