"""The paper's evaluation metrics, in one place: ARI of the learned concepts (§IV-C), PAR of
the discovered words and place names (§IV-B), localization error e_t and EAR (§IV-E)."""

from __future__ import annotations

import jax.numpy as jnp

from kernels.contingency import ari as _ari
from spcoa_jax.speech.par import name_par, par_batch

__all__ = ["EAR_THRESHOLD_M", "ari", "ear", "localization_error", "name_par", "par_batch"]

EAR_THRESHOLD_M = 0.5


def ari(a, b, na: int | None = None, nb: int | None = None) -> jnp.ndarray:
    """Adjusted Rand index between two integer labelings; ``na``, ``nb`` bound their values
    (default: the largest value + 1; fixed bounds let repeated calls share one compilation)."""
    a, b = jnp.asarray(a), jnp.asarray(b)
    return _ari(a, b, int(a.max()) + 1 if na is None else na, int(b.max()) + 1 if nb is None else nb)


def localization_error(estimate: jnp.ndarray, x_true: jnp.ndarray) -> jnp.ndarray:
    """e_t = ‖x̄_t − x*_t‖ on the floor plane (eq. 24), for ``[..., T, ≥2]`` arrays → ``[..., T]``."""
    return jnp.linalg.norm(estimate[..., :2] - x_true[..., :2], axis=-1)


def ear(errors: jnp.ndarray, threshold: float = EAR_THRESHOLD_M) -> jnp.ndarray:
    """Estimation accuracy rate: the fraction of steps with e_t below ``threshold`` (0.5 m)."""
    return jnp.mean(errors < threshold, axis=-1)
