"""Evaluation metrics of the paper: localization error e_t and EAR (§IV-E).

ARI (§IV-C) and PAR (§IV-B) live beside the code they score and are re-exported here once
those parts exist, so experiments import every metric from one place.
"""

from __future__ import annotations

import jax.numpy as jnp

EAR_THRESHOLD_M = 0.5


def localization_error(estimate: jnp.ndarray, x_true: jnp.ndarray) -> jnp.ndarray:
    """e_t = ‖x̄_t − x*_t‖ on the floor plane (eq. 24), for ``[..., T, ≥2]`` arrays → ``[..., T]``."""
    return jnp.linalg.norm(estimate[..., :2] - x_true[..., :2], axis=-1)


def ear(errors: jnp.ndarray, threshold: float = EAR_THRESHOLD_M) -> jnp.ndarray:
    """Estimation accuracy rate: the fraction of steps with e_t below ``threshold`` (0.5 m)."""
    return jnp.mean(errors < threshold, axis=-1)
