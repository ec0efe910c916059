"""Resampling schemes for particle filters, interchangeable by name.

Every scheme has the signature ``(key, log_w [M], num_samples) -> indices [num_samples] int32``.
``log_w`` are *unnormalized log-weights*: any finite shift is allowed and ``-inf`` marks a
particle with zero weight, which is never drawn. If no particle has positive weight the filter
carries no information, and all particles are treated as equally likely (no NaN leaves).

Systematic and stratified resampling need no search: with N strata, the number of strata points
below each cumulative weight is computed in closed form, and those counts are turned into
indices by one scatter and one prefix sum, O(M + N). Multinomial (and residual's remainder) draw
unsorted uniforms and find them with a binary search, O(N log M). Counts and indices stay exact
integers while N < 2**24 (float32 holds every integer below that).
"""

from __future__ import annotations

import numbers
from functools import partial

import jax
import jax.numpy as jnp


def _check(log_w, num_samples) -> None:
    if jnp.ndim(log_w) != 1 or jnp.shape(log_w)[0] == 0:
        raise ValueError(f"log_w must have shape [M] with M >= 1, got {jnp.shape(log_w)}")
    if not isinstance(num_samples, numbers.Integral) or num_samples < 1:
        raise ValueError(f"num_samples must be a positive int, got {num_samples!r}")


def _linear_weights(log_w: jnp.ndarray) -> jnp.ndarray:
    """Weights scaled so the largest is 1; all ones when every log-weight is -inf."""
    top = jnp.max(log_w)
    w = jnp.exp(log_w - jnp.where(jnp.isfinite(top), top, 0.0))
    return jnp.where(top == -jnp.inf, jnp.ones_like(w), w)


def _cdf(w: jnp.ndarray) -> jnp.ndarray:
    """Normalized cumulative weights: non-decreasing, flat across zero weights, last entry 1.

    XLA computes cumsum as a blocked tree, which groups the additions differently for
    neighbouring entries, so a zero-weight particle's cumulative weight can differ from its
    predecessor's by rounding, opening a tiny interval that would let it be drawn. Filling
    zero-weight entries forward with a running max makes them exact copies. Entries equal to
    the total are set to exactly 1 (the division may be done as a reciprocal multiply), so a
    uniform in [0, 1) always lands on a positive-weight particle.
    """
    c = jax.lax.cummax(jnp.where(w > 0, jnp.cumsum(w), 0.0))
    total = c[-1]
    return jnp.where(c >= total, 1.0, c / jnp.where(total > 0, total, 1.0))


def _indices_from_counts(cum_counts: jnp.ndarray, num_samples: int) -> jnp.ndarray:
    """Indices [N] from cumulative copy counts [M] (non-decreasing, last = N).

    Sample j belongs to the particle i with cum_counts[i-1] <= j < cum_counts[i], i.e. its index
    is the number of particles whose cumulative count is <= j.
    """
    marks = jnp.zeros(num_samples + 1, jnp.int32).at[cum_counts[:-1]].add(1)
    return jnp.cumsum(marks[:num_samples], dtype=jnp.int32)


def _stratified_indices(log_w: jnp.ndarray, offsets: jnp.ndarray) -> jnp.ndarray:
    """Inverse-CDF draws at the strata points u_j = (j + offsets[j]) / N, offsets in [0, 1).

    The number of points below a cumulative weight c is ⌊Nc⌋ plus one if the stratum ⌊Nc⌋ has its
    point below Nc, which needs no search.
    """
    n = offsets.shape[0]
    a = n * _cdf(_linear_weights(log_w))
    whole = jnp.floor(a)
    stratum = jnp.minimum(whole, n - 1).astype(jnp.int32)
    cum_counts = whole.astype(jnp.int32) + (offsets[stratum] < a - whole)
    return _indices_from_counts(cum_counts, n)


def _search(w: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
    """Inverse CDF of weights ``w`` at uniforms ``u`` in [0, 1)."""
    return jnp.searchsorted(_cdf(w), u, side="right").astype(jnp.int32)


@partial(jax.jit, static_argnames="num_samples")
def systematic(key: jax.Array, log_w: jnp.ndarray, num_samples: int) -> jnp.ndarray:
    """Systematic resampling: one uniform offset shared by N evenly spaced points.

    Particle i gets ⌊N w_i⌋ or ⌈N w_i⌉ copies.
    """
    _check(log_w, num_samples)
    offset = jax.random.uniform(key, (), log_w.dtype)
    return _stratified_indices(log_w, jnp.full(num_samples, offset))


@partial(jax.jit, static_argnames="num_samples")
def stratified(key: jax.Array, log_w: jnp.ndarray, num_samples: int) -> jnp.ndarray:
    """Stratified resampling: one independent uniform in each of N equal strata of [0, 1)."""
    _check(log_w, num_samples)
    return _stratified_indices(log_w, jax.random.uniform(key, (num_samples,), log_w.dtype))


@partial(jax.jit, static_argnames="num_samples")
def multinomial(key: jax.Array, log_w: jnp.ndarray, num_samples: int) -> jnp.ndarray:
    """Multinomial resampling: N independent draws from Categorical(w)."""
    _check(log_w, num_samples)
    return _search(_linear_weights(log_w), jax.random.uniform(key, (num_samples,), log_w.dtype))


@partial(jax.jit, static_argnames="num_samples")
def residual(key: jax.Array, log_w: jnp.ndarray, num_samples: int) -> jnp.ndarray:
    """Residual resampling: ⌊N w_i⌋ copies of each particle, the R left over drawn multinomially
    from the residuals N w_i - ⌊N w_i⌋.

    Shapes stay static: N multinomial draws are made and the last R positions take them (the
    draws are i.i.d., so any R of them are a sample of R).
    """
    _check(log_w, num_samples)
    w = _linear_weights(log_w)
    scaled = w * (num_samples / jnp.sum(w))
    copies = jnp.floor(scaled)
    # float32 sums of w may exceed 1 by rounding; never schedule more than N deterministic copies.
    cum_copies = jnp.minimum(jnp.cumsum(copies.astype(jnp.int32), dtype=jnp.int32), num_samples)
    deterministic = _indices_from_counts(cum_copies, num_samples)
    remainder = _search(scaled - copies, jax.random.uniform(key, (num_samples,), log_w.dtype))
    return jnp.where(jnp.arange(num_samples) < cum_copies[-1], deterministic, remainder)


RESAMPLERS = {
    "systematic": systematic,
    "stratified": stratified,
    "multinomial": multinomial,
    "residual": residual,
}


def ess(log_w: jnp.ndarray) -> jnp.ndarray:
    """Effective sample size (Σ w)² / Σ w² of unnormalized log-weights; 0 when all are -inf."""
    lse = jax.nn.logsumexp(log_w)
    lse2 = jax.nn.logsumexp(2.0 * log_w)
    some = jnp.isfinite(lse)
    # -inf - -inf would be NaN; substitute finite values and select 0 afterwards.
    value = jnp.exp(2.0 * jnp.where(some, lse, 0.0) - jnp.where(some, lse2, 0.0))
    return jnp.where(some, value, 0.0)


def resample_if_needed(key: jax.Array, log_w: jnp.ndarray, threshold: float = 0.5,
                       scheme: str = "systematic") -> tuple[jnp.ndarray, jnp.ndarray]:
    """Resample M particles only when ESS < threshold · M (jittable; ``scheme`` is static).

    Returns (indices [M], log_w [M]): resampled indices and uniform normalized log-weights
    (-log M), or ``arange(M)`` and the log-weights unchanged.
    """
    num = log_w.shape[0]
    resample = RESAMPLERS[scheme]

    def draw(_):
        return resample(key, log_w, num), jnp.full_like(log_w, -jnp.log(num))

    def keep(_):
        return jnp.arange(num, dtype=jnp.int32), log_w

    return jax.lax.cond(ess(log_w) < threshold * num, draw, keep, None)
