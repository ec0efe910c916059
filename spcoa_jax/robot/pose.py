"""Weighted summaries of particle sets."""

from __future__ import annotations

import jax.numpy as jnp


def weighted_pose_mean(x: jnp.ndarray, log_w: jnp.ndarray) -> jnp.ndarray:
    """Weighted mean pose of particles ``x [M, 3]`` with normalized ``log_w [M]``.

    Position: x̄_t = Σ w_i x_i (the paper's estimate in eq. 24). Heading: the circular mean, so
    particles at ±π average to π rather than 0.
    """
    w = jnp.exp(log_w)
    xy = w @ x[:, :2]
    yaw = jnp.arctan2(w @ jnp.sin(x[:, 2]), w @ jnp.cos(x[:, 2]))
    return jnp.concatenate([xy, yaw[None]])
