"""Monte Carlo localization (the paper's Algorithm 2) as one ``jax.lax.scan`` over time.

Each step moves every particle with the odometry motion model, weights it by the sensor model
p(z_t | x_t) and by an optional extra per-step log-likelihood (the hook through which
concept-aided MCL multiplies in p(O_t | x_t, Θ), eq. 23), records the estimates, and resamples
when the effective sample size falls below a threshold. With ``lag > 0`` the fixed-lag smoother
rides along in the carry. Batching over trials is ``jax.vmap`` over :func:`mcl`.

Recovery (``MCLConfig.inject``) is augmented MCL (Probabilistic Robotics table 8.3): short- and
long-term averages w_fast, w_slow of the measurement likelihood p(z_t | z_{1:t-1}) ride in the
carry, and when the short-term one falls below the long-term one a fraction
max(0, 1 - w_fast / w_slow) of the particles is replaced after resampling by fresh poses, drawn
uniform over free space (``"uniform"``, for a kidnapped robot) or around the current estimate
(``"local"``, for a tracking filter that has slipped off a robot whose odometry slid).
With ``evidence_scale`` = 1 the averages are the book's; a scan of many independent beams makes
p(z_t | past) span orders of magnitude from one view to the next (e^100 over SIGVerseV2's run),
so the arithmetic w_slow is set by the best view ever seen and w_fast falls below it on every
ordinary one. Averaging p^(1/B), the per-beam geometric mean of a B-beam scan, keeps the ratio
about how well the particles explain the beams rather than about how many beams hit something.
A fresh particle takes over the smoother history of the particle it replaces (it has none of
its own), so smoothed estimates right after an injection lean on the replaced histories.
"""

from __future__ import annotations

from functools import partial
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

from kernels.resampling import ess, resample_if_needed
from spcoa_jax.localize import smoother
from spcoa_jax.localize.motion import OdometryNoise, sample_motion, wrap_angle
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
    inject: str = "none"        # recovery: "none", "uniform" (over free space) or "local"
    alpha_slow: float = 0.001   # decay rate of w_slow (table 8.3's α_slow)
    alpha_fast: float = 0.1     # decay rate of w_fast (α_fast >> α_slow)
    inject_std: tuple = (0.3, 0.3, 0.3)  # "local": std of fresh poses (m, m, rad)
    evidence_scale: float = 1.0  # w_avg = p(z_t | past)^(1/scale); the number of beams: per beam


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
    injected: jnp.ndarray


class Recovery(NamedTuple):
    """log w_slow, log w_fast: long- and short-term averages of p(z_t | past) (table 8.3)."""

    log_slow: jnp.ndarray
    log_fast: jnp.ndarray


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
        extra_data=None, grid: OccupancyGrid | None = None):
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
      grid: the map fresh poses are drawn on; needed with ``config.inject == "uniform"``.
    Returns:
      (final Particles, MCLTrace).
    """
    if config.inject not in INJECTIONS:
        raise ValueError(f"MCLConfig.inject must be one of {INJECTIONS}, got {config.inject!r}")
    if config.inject == "uniform" and grid is None:
        raise ValueError('MCLConfig(inject="uniform") needs the grid to draw free poses on')
    return _mcl(key, particles, u, z, sensor_model, noise, extra_params, extra_data, grid, config,
                _no_extra if extra is None else extra)


INJECTIONS = ("none", "uniform", "local")


def injection_rate(recovery: Recovery, log_evidence: jnp.ndarray, config: MCLConfig):
    """Table 8.3, lines 10-13 in log space: the updated (w_slow, w_fast) and the fraction
    max(0, 1 - w_fast / w_slow) of particles to replace. Both averages start at 0 (-inf), so
    nothing is injected until w_slow has seen a run of evidence."""
    a_slow, a_fast = config.alpha_slow, config.alpha_fast
    log_slow = jnp.logaddexp(jnp.log1p(-a_slow) + recovery.log_slow, jnp.log(a_slow) + log_evidence)
    log_fast = jnp.logaddexp(jnp.log1p(-a_fast) + recovery.log_fast, jnp.log(a_fast) + log_evidence)
    rate = jnp.where(log_fast < log_slow, -jnp.expm1(log_fast - log_slow), 0.0)
    return Recovery(log_slow, log_fast), rate


def _fresh_poses(key, x, log_w, grid, config: MCLConfig):
    """Candidate recovery poses [M, 3] from the injection distribution."""
    if config.inject == "uniform":
        return sample_free_poses(key, grid, x.shape[0])
    centre = weighted_pose_mean(x, log_w)
    std = jnp.asarray(config.inject_std, x.dtype)
    fresh = centre + std * jax.random.normal(key, x.shape, x.dtype)
    return fresh.at[:, 2].set(wrap_angle(fresh[:, 2]))


@partial(jax.jit, static_argnums=(9, 10))
def _mcl(key, particles, u, z, sensor_model, noise, extra_params, extra_data, grid, config, extra):
    steps, num = u.shape[0], particles.x.shape[0]
    smoothing = config.lag > 0
    injecting = config.inject != "none"
    keys = jax.random.split(key, steps)

    def step(carry, inputs):
        parts, buffer, recovery = carry
        key_t, u_t, z_t, data_t = inputs
        k_motion, k_resample = jax.random.split(key_t)
        if injecting:  # the plain filter's draws stay as they were without recovery
            k_resample, k_pick, k_fresh = jax.random.split(k_resample, 3)
        x = sample_motion(k_motion, parts.x, u_t, noise)
        log_w = parts.log_w + sensor_model.log_likelihood(z_t, x) + extra(extra_params, data_t, x)
        log_evidence = jax.scipy.special.logsumexp(log_w)
        finite = jnp.isfinite(log_evidence)
        # A step where every particle is impossible keeps the old weights instead of NaN.
        log_w = jnp.where(finite, log_w - log_evidence, parts.log_w)
        mean = weighted_pose_mean(x, log_w)
        delayed = mean
        if smoothing:
            delayed, buffer = smoother.push(buffer, x, log_w)
        n_eff = ess(log_w)
        threshold, rate = config.ess_threshold, jnp.float32(0.0)
        if injecting:
            recovery, rate = injection_rate(
                recovery, jnp.where(finite, log_evidence, -1e30) / config.evidence_scale, config)
            # injected poses replace resampled ones, so a step that injects resamples
            threshold = jnp.where(rate > 0, jnp.inf, threshold)
        idx, log_w_next = resample_if_needed(k_resample, log_w, threshold, config.resampler)
        if smoothing:
            buffer = smoother.reindex(buffer, idx)
        x_next = x[idx]
        if injecting:
            replace = jax.random.uniform(k_pick, (num,)) < rate
            x_next = jax.lax.cond(
                rate > 0, lambda: jnp.where(replace[:, None],
                                            _fresh_poses(k_fresh, x, log_w, grid, config), x_next),
                lambda: x_next)
            rate = jnp.mean(replace)  # the fraction actually replaced, for the trace
        out = (mean, delayed, n_eff, n_eff < threshold * num, log_evidence, rate)
        return (Particles(x_next, log_w_next), buffer, recovery), out

    buffer0 = smoother.init(config.lag, particles.x) if smoothing else None
    recovery0 = Recovery(jnp.float32(-jnp.inf), jnp.float32(-jnp.inf))
    (final, buffer, _), (mean, delayed, n_eff, resampled, log_ev, injected) = jax.lax.scan(
        step, (particles, buffer0, recovery0), (keys, u, z, extra_data))
    smoothed = smoother.assemble(delayed, smoother.flush(buffer, final.log_w)) if smoothing else mean
    return final, MCLTrace(mean, smoothed, n_eff, resampled, log_ev, injected)
