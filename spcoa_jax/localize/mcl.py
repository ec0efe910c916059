"""Monte Carlo localization (the paper's Algorithm 2) as one ``jax.lax.scan`` over time.

Each step moves every particle with the odometry motion model, weights it by the sensor model
p(z_t | x_t) and by an optional extra per-step log-likelihood (the hook through which
concept-aided MCL multiplies in p(O_t | x_t, Θ), eq. 23), records the estimates, and resamples
when the effective sample size falls below a threshold. With ``lag > 0`` the fixed-lag smoother
rides along in the carry. Batching over trials is ``jax.vmap`` over :func:`mcl`.
"""

from __future__ import annotations

from functools import partial
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

from kernels.resampling import ess, resample_if_needed
from spcoa_jax.localize import smoother
from spcoa_jax.localize.motion import OdometryNoise, sample_motion
from spcoa_jax.localize.pose import weighted_pose_mean
from spcoa_jax.world.grid import OccupancyGrid, sample_free_poses

ExtraLogLik = Callable[[Any, Any, jnp.ndarray], jnp.ndarray]
"""``extra(params, data_t, x [M, 3]) -> [M]``: an extra log-likelihood term for step t.

It must be a module-level function (it selects compiled code); ``params`` (e.g. Θ) and the
per-step ``data_t`` are arrays, so new values reuse the compiled scan."""


class Particles(NamedTuple):
    """x: [M, 3] poses; log_w: [M] normalized log-weights (logsumexp = 0)."""

    x: jnp.ndarray
    log_w: jnp.ndarray


class MCLConfig(NamedTuple):
    """Static settings (hashable: they select code, not data)."""

    resampler: str = "systematic"
    ess_threshold: float = 0.5  # resample when ESS < threshold·M; 1.0 resamples every step
    lag: int = 0                # fixed-lag smoothing lag in steps; 0 turns the smoother off


class MCLTrace(NamedTuple):
    """Per-step outputs.

    mean: [T, 3] filtered weighted-mean pose; smoothed: [T, 3] fixed-lag smoothed mean (equal to
    ``mean`` when lag = 0); ess: [T] before resampling; resampled: [T] bool; log_evidence: [T]
    log p(z_t, extra_t | past), the increment of the run's marginal log-likelihood.
    """

    mean: jnp.ndarray
    smoothed: jnp.ndarray
    ess: jnp.ndarray
    resampled: jnp.ndarray
    log_evidence: jnp.ndarray


def particles_at(x0: jnp.ndarray, num_particles: int) -> Particles:
    """Every particle at the known start pose (the paper's tracking setting)."""
    x = jnp.broadcast_to(jnp.asarray(x0, jnp.float32), (num_particles, 3))
    return Particles(x, jnp.full(num_particles, -jnp.log(num_particles), jnp.float32))


def particles_uniform(key, grid: OccupancyGrid, num_particles: int) -> Particles:
    """Particles uniform over free space (global localization)."""
    x = sample_free_poses(key, grid, num_particles)
    return Particles(x, jnp.full(num_particles, -jnp.log(num_particles), jnp.float32))


def _no_extra(params, data_t, x):
    del params, data_t
    return jnp.zeros(x.shape[0], jnp.float32)


def mcl(key, particles: Particles, u: jnp.ndarray, z: jnp.ndarray, sensor_model, noise: OdometryNoise,
        config: MCLConfig = MCLConfig(), extra: ExtraLogLik | None = None, extra_params=None,
        extra_data=None):
    """Run MCL over a stream.

    Args:
      key: PRNG key.
      particles: initial particle set.
      u: [T, 3] odometry increments; z: [T, B] range scans.
      sensor_model: any PyTree with ``log_likelihood(z_t [B], x [M, 3]) -> [M]``
        (``LikelihoodField`` or ``BeamModel``).
      noise: odometry noise α1..α4.
      config: resampler, ESS threshold, smoothing lag (static).
      extra: optional ``extra(params, data_t, x) -> [M]`` log-likelihood added at every step,
        with ``extra_params`` any PyTree and ``extra_data`` a PyTree whose leaves have leading
        axis T (``data_t`` is its slice t).
    Returns:
      (final Particles, MCLTrace).
    """
    return _mcl(key, particles, u, z, sensor_model, noise, extra_params, extra_data, config,
                _no_extra if extra is None else extra)


@partial(jax.jit, static_argnums=(8, 9))
def _mcl(key, particles, u, z, sensor_model, noise, extra_params, extra_data, config, extra):
    steps, num = u.shape[0], particles.x.shape[0]
    smoothing = config.lag > 0
    keys = jax.random.split(key, steps)

    def step(carry, inputs):
        parts, buffer = carry
        key_t, u_t, z_t, data_t = inputs
        k_motion, k_resample = jax.random.split(key_t)
        x = sample_motion(k_motion, parts.x, u_t, noise)
        log_w = parts.log_w + sensor_model.log_likelihood(z_t, x) + extra(extra_params, data_t, x)
        log_evidence = jax.scipy.special.logsumexp(log_w)
        # A step where every particle is impossible keeps the old weights instead of NaN.
        log_w = jnp.where(jnp.isfinite(log_evidence), log_w - log_evidence, parts.log_w)
        mean = weighted_pose_mean(x, log_w)
        delayed = mean
        if smoothing:
            delayed, buffer = smoother.push(buffer, x, log_w)
        n_eff = ess(log_w)
        idx, log_w = resample_if_needed(k_resample, log_w, config.ess_threshold, config.resampler)
        if smoothing:
            buffer = smoother.reindex(buffer, idx)
        out = (mean, delayed, n_eff, n_eff < config.ess_threshold * num, log_evidence)
        return (Particles(x[idx], log_w), buffer), out

    buffer0 = smoother.init(config.lag, particles.x) if smoothing else None
    (final, buffer), (mean, delayed, n_eff, resampled, log_ev) = jax.lax.scan(
        step, (particles, buffer0), (keys, u, z, extra_data))
    smoothed = smoother.assemble(delayed, smoother.flush(buffer, final.log_w)) if smoothing else mean
    return final, MCLTrace(mean, smoothed, n_eff, resampled, log_ev)
