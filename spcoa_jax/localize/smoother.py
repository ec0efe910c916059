"""Monte Carlo fixed-lag smoother (Kitagawa 2014) by ancestor tracing in a ring buffer.

The buffer keeps each current particle's own history for the last ``L`` steps. Resampling
reorders the histories together with the particles, so the weights of step t applied to the
history of step t-L give p(x_{t-L} | u_{1:t}, z_{1:t}); no backward pass is needed.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from spcoa_jax.robot.pose import weighted_pose_mean


class LagBuffer(NamedTuple):
    """x: [L, M, 3] particle histories, slot ``t mod L`` holds step t; t: [] steps pushed so far."""

    x: jnp.ndarray
    t: jnp.ndarray


def init(lag: int, x0: jnp.ndarray) -> LagBuffer:
    """A buffer whose slots all hold the initial particles ``x0 [M, 3]``."""
    return LagBuffer(jnp.broadcast_to(x0, (lag, *x0.shape)), jnp.int32(0))


def push(buffer: LagBuffer, x: jnp.ndarray, log_w: jnp.ndarray):
    """Estimate x_{t-L} with the step-t weights, then store the step-t particles in its slot.

    Returns (smoothed mean pose of step t-L [3], new buffer).
    """
    slot = buffer.t % buffer.x.shape[0]
    oldest = weighted_pose_mean(buffer.x[slot], log_w)
    return oldest, LagBuffer(buffer.x.at[slot].set(x), buffer.t + 1)


def reindex(buffer: LagBuffer, idx: jnp.ndarray) -> LagBuffer:
    """Carry the histories along with resampled particles ``idx [M]``."""
    return buffer._replace(x=buffer.x[:, idx])


def flush(buffer: LagBuffer, log_w: jnp.ndarray) -> jnp.ndarray:
    """Smoothed means [L, 3] of the last L steps, oldest first, from the final weights."""
    lag = buffer.x.shape[0]
    slots = (buffer.t + jnp.arange(lag)) % lag
    return jax.vmap(weighted_pose_mean, in_axes=(0, None))(buffer.x[slots], log_w)


def assemble(delayed: jnp.ndarray, tail: jnp.ndarray) -> jnp.ndarray:
    """The smoothed trajectory [T, 3] from the per-step outputs of :func:`push` (``delayed[t]``
    estimates step t-L) and the :func:`flush` of the last L steps."""
    steps, lag = delayed.shape[0], tail.shape[0]
    return jnp.concatenate([delayed[lag:], tail])[-steps:]
