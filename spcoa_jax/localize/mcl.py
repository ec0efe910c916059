"""Monte Carlo localization (the paper's Algorithm 2) as one ``jax.lax.scan`` over time.

Each step moves every particle with the odometry motion model, weights it by the sensor model
p(z_t | x_t) and by an optional extra per-step log-likelihood (the hook through which
concept-aided MCL multiplies in p(O_t | x_t, Θ), eq. 23), records the estimates, and resamples
when the effective sample size falls below a threshold. With ``lag > 0`` the fixed-lag smoother
rides along in the carry. Batching over trials is ``jax.vmap`` over :func:`mcl`.

A hook (:class:`LogLikelihoodHook`, :class:`ProposalHook`) is a ``jax.tree_util.Partial`` of a
module-level function and its parameters: the function selects compiled code, the parameters
(Θ, ε, ...) are traced, so new values reuse the compiled scan. Its per-step data (leading axis
T) is passed beside it and sliced by the scan.

Recovery (``MCLConfig.inject``) is augmented MCL (Probabilistic Robotics table 8.3): short- and
long-term averages w_fast, w_slow of the measurement likelihood p(z_t | z_{1:t-1}) ride in the
carry, and when the short-term one falls below the long-term one a fraction
max(0, 1 - w_fast / w_slow) of the particles is replaced after resampling by fresh poses, drawn
uniform over free space (``"uniform"``, for a kidnapped robot) or around the current estimate
(``"local"``, for a tracking filter that has slipped off a robot whose odometry slid).
With ``evidence_scale`` = 1 the averages are the book's; a scan of many independent beams makes
p(z_t | past) span orders of magnitude from one view to the next, so the arithmetic w_slow is
set by the best view ever seen and w_fast falls below it on every ordinary one. Averaging
p^(1/B), the per-beam geometric mean of a B-beam scan, keeps the ratio about how well the
particles explain the beams rather than about how many beams hit something.
A fresh particle takes over the smoother history of the particle it replaces (it has none of
its own), so smoothed estimates right after an injection lean on the replaced histories.

Given the map, the motion model is the map-consistent one of Probabilistic Robotics §5.6,
p(x_t | u_t, x_{t-1}, m) ∝ p(x_t | u_t, x_{t-1}) p(x_t | m), with p(x_t | m) uniform over the
free cells and exp(``MCLConfig.off_free_log_p``) ≈ 0 elsewhere: a robot never stands inside
furniture or off the map. Without it a cloud that settled on a wrong mode walks through walls
and off the map (the likelihood field scores an off-map pose no worse than a wrong on-map one).
The predicted weights are normalized after the prior (the motion model's normalizer), so the
evidence stays that of the measurements alone. A cloud that is off the free cells as a whole
has no particle left that the map allows: with ``restart_lost`` the filter then knows it is
lost and restarts from the prior p(x | m), uniform over the free cells (global localization
again); without it the cloud keeps its relative weights and walks on through walls.

A proposal hook (``propose``) adds particles from an outside source of evidence, e.g. the pose
distribution of a heard place name (Mixture-MCL, Thrun, Fox, Burgard & Dellaert 2001): at a
step where it returns a rate ρ > 0, a random fraction r ≈ ρ of the moved particles is replaced
by its fresh poses x_j ~ q before the step's weighting. Each fresh pose carries the importance
weight bel⁻(x_j) / q(x_j), bel⁻ the predicted belief as a kernel density of the moved cloud
(:func:`predicted_log_density`), so kept and fresh particles are two estimates of the same
bel⁻, mixed in the proportion actually drawn (:func:`mixture_log_weights`); the step's
measurements then weight both alike, and the filter still estimates the posterior.
"""

from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple, Protocol

import jax
import jax.numpy as jnp
from jax.scipy.special import logsumexp
from jax.tree_util import Partial

from kernels.resampling import ess, resample_if_needed
from spcoa_jax.localize import smoother
from spcoa_jax.robot.grid import OccupancyGrid, free_mask, sample_free_poses, world_to_cell
from spcoa_jax.robot.motion import OdometryNoise, sample_motion, wrap_angle
from spcoa_jax.robot.pose import weighted_pose_mean
from spcoa_jax.robot.sensor import SensorModel, scan_log_likelihood


class LogLikelihoodHook(Protocol):
    """``extra(data_t, x [M, 3]) -> [M]``: an extra log-likelihood term of step t, e.g.
    ``Partial(concept_log_likelihood, speech_evidence(theta))``; ``data_t`` is slice t of the
    per-step data passed beside it."""

    def __call__(self, data_t: Any, x: jnp.ndarray) -> jnp.ndarray: ...


class Proposal(NamedTuple):
    """A proposal hook's answer for step t: x [M, 3] fresh poses drawn from q; log_w [M] their
    log importance weights log bel⁻(x_j) − log q(x_j), up to a constant; rate [] the fraction of
    the particles to replace by them (0: none this step)."""

    x: jnp.ndarray
    log_w: jnp.ndarray
    rate: jnp.ndarray


class ProposalHook(Protocol):
    """``propose(data_t, key, x [M, 3], log_w [M]) -> Proposal``: fresh poses for step t, their
    importance weights and the fraction to replace.

    ``x`` are the particles of step t after the motion update and ``log_w`` their weights before
    the step's measurements: the predicted belief bel⁻ that the weights are taken against."""

    def __call__(self, data_t: Any, key: jax.Array, x: jnp.ndarray,
                 log_w: jnp.ndarray) -> Proposal: ...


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
    off_free_log_p: float = -1e4  # log p(x | m) off the free cells, with a grid; 0: map ignored
    restart_lost: bool = False  # with the map prior: a cloud wholly off the free cells restarts
                                # uniform over them (global localization; see the module doc)


class MCLTrace(NamedTuple):
    """Per-step outputs.

    mean: [T, 3] filtered weighted-mean pose; smoothed: [T, 3] fixed-lag smoothed mean (equal to
    ``mean`` when lag = 0); ess: [T] before resampling; resampled: [T] bool; log_evidence: [T]
    log p(z_t, extra_t | past), the increment of the run's marginal log-likelihood;
    injected: [T] fraction of the particles replaced by recovery poses plus that replaced by
    proposal poses (1 at a restart, ``restart_lost``).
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


def _no_extra(data_t, x):
    del data_t
    return jnp.zeros(x.shape[0], jnp.float32)


def mcl(key, particles: Particles, u: jnp.ndarray, z: jnp.ndarray, sensor_model: SensorModel,
        noise: OdometryNoise, config: MCLConfig = MCLConfig(), grid: OccupancyGrid | None = None,
        extra: LogLikelihoodHook | None = None, extra_data=None,
        propose: ProposalHook | None = None, propose_data=None):
    """Run MCL over a stream.

    Args:
      key: PRNG key.
      particles: initial particle set.
      u: [T, 3] odometry increments; z: [T, B] range scans.
      sensor_model: the composed sensor model (a ``SensorModel`` PyTree, e.g. a Problem's).
      noise: odometry noise α1..α4.
      config: resampler, ESS threshold, smoothing lag (static).
      grid: the map: poses off its free cells get p(x | m) = exp(``config.off_free_log_p``)
        at every step; needed with ``config.inject == "uniform"`` (fresh poses are drawn on it).
      extra: optional log-likelihood hook (a ``jax.tree_util.Partial``) added at every step,
        with ``extra_data`` a PyTree whose leaves have leading axis T (``data_t`` is its slice t).
      propose: optional proposal hook (a ``Partial``) run at every step, with ``propose_data``
        as for ``extra``; its draws use a key of their own, so the motion and resampling draws
        before its first rate > 0 are those of the filter without it (common random numbers).
    Returns:
      (final Particles, MCLTrace).
    """
    if config.inject not in INJECTIONS:
        raise ValueError(f"MCLConfig.inject must be one of {INJECTIONS}, got {config.inject!r}")
    if not -float("inf") < config.off_free_log_p <= 0.0:
        raise ValueError("MCLConfig.off_free_log_p must be finite and <= 0, "
                         f"got {config.off_free_log_p}")
    if config.inject == "uniform" and grid is None:
        raise ValueError('MCLConfig(inject="uniform") needs the grid to draw free poses on')
    return _mcl(key, particles, u, z, sensor_model, noise, grid,
                Partial(_no_extra) if extra is None else extra, extra_data, propose,
                propose_data, config)


INJECTIONS = ("none", "uniform", "local")
PROPOSAL_KEY, LOST_KEY = 1, 2
"""fold_in numbers of a step's proposal and lost-robot restart keys: folded, not split off
the step key, so that a filter without them draws as it did."""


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


def mixture_log_weights(log_w, take, log_w_fresh):
    """[M] normalized log-weights of a set whose particles ``take [M]`` (a pose-independent
    random subset) were replaced by fresh draws of log importance weights ``log_w_fresh [M]``.

    The kept particles and the fresh ones are two estimates of the same predicted belief, mixed
    in the fraction r actually replaced: the kept weights renormalized over the kept set times
    1 − r, the fresh ones self-normalized over the fresh set times r. With nothing replaced
    ``log_w`` comes back unchanged; a side whose weights are all zero gets none of the mass."""
    log_kept = logsumexp(jnp.where(take, -jnp.inf, log_w))
    log_new = logsumexp(jnp.where(take, log_w_fresh, -jnp.inf))
    has_kept, has_new = jnp.isfinite(log_kept), jnp.isfinite(log_new)
    r = jnp.where(has_new, jnp.where(has_kept, jnp.mean(take.astype(log_w.dtype)), 1.0), 0.0)
    log_r = jnp.log(jnp.where(has_new, r, 1.0))
    log_1mr = jnp.log1p(-jnp.where(has_kept, r, 0.0))
    kept = log_w - jnp.where(has_kept, log_kept, 0.0) + log_1mr
    new = log_w_fresh - jnp.where(has_new, log_new, 0.0) + log_r
    mixed = jnp.where(take, jnp.where(has_new, new, -jnp.inf), jnp.where(has_kept, kept, -jnp.inf))
    return jnp.where(jnp.any(take), mixed, log_w)


KDE_FLOOR = (0.05, 0.05)  # bandwidth floor of predicted_log_density: m (position), rad (heading)


def predicted_log_density(x, log_w, at, floor=KDE_FLOOR):
    """[N] log bel(at_n) of the weighted particle set (x [M, 3], normalized log_w [M]) as a
    kernel density: a Gaussian kernel in position, of the cloud's weighted covariance, and a
    von Mises kernel in heading (a density on the circle), both scaled by Silverman's factor
    (n (d + 2) / 4)^(−1/(d + 4)) for d = 3 and n the effective sample size.

    The floor (m, rad) is added to each bandwidth in quadrature: a cloud that collapsed onto a
    few duplicates (a robot standing still) has no spread of its own, and the likelihood field
    resolves nothing finer than its map's cells (0.05-0.1 m), so a narrower kernel would only
    add variance to the importance weights."""
    w = jnp.exp(log_w)
    d = 3
    factor2 = (jnp.maximum(1.0 / jnp.sum(w * w), 1.0) * (d + 2) / 4.0) ** (-2.0 / (d + 4))
    centre = w @ x[:, :2]
    dev = x[:, :2] - centre
    cov = (w[:, None] * dev).T @ dev
    chol = jnp.linalg.cholesky(factor2 * cov + floor[0] ** 2 * jnp.eye(2, dtype=x.dtype))
    inv = jax.scipy.linalg.solve_triangular(chol, jnp.eye(2, dtype=x.dtype), lower=True)
    a, b = (at[:, :2] - centre) @ inv.T, dev @ inv.T          # whitened, about the cloud's mean
    # heading: the circular variance −2 log R of the mean resultant length R
    resultant = jnp.hypot(w @ jnp.cos(x[:, 2]), w @ jnp.sin(x[:, 2]))
    var_yaw = -2.0 * jnp.log(jnp.clip(resultant, 1e-30, 1.0))
    kappa = 1.0 / (factor2 * var_yaw + floor[1] ** 2)
    log_norm = (jnp.sum(jnp.log(jnp.diagonal(chol))) + jnp.log(2.0 * jnp.pi)
                + jnp.log(2.0 * jnp.pi * jax.scipy.special.i0e(kappa)) + kappa)
    # −|a − b|² / 2 + κ cos(θ_a − θ_b) as one [N, M] product, the N·M kernel terms' only cost
    unit = lambda yaw: jnp.stack([jnp.cos(yaw), jnp.sin(yaw)], axis=1)
    left = jnp.concatenate([a, kappa * unit(at[:, 2])], 1)                  # [N, 4]
    right = jnp.concatenate([b, unit(x[:, 2])], 1)                          # [M, 4]
    terms = (left @ right.T - 0.5 * jnp.sum(a * a, 1)[:, None]
             + (log_w - 0.5 * jnp.sum(b * b, 1))[None, :])
    return logsumexp(terms, axis=1) - log_norm


def map_log_prior(free: jnp.ndarray, grid: OccupancyGrid, x: jnp.ndarray,
                  off_free_log_p) -> jnp.ndarray:
    """[M] log p(x | m) up to a constant: 0 on the ``free [H, W]`` cells of ``grid``,
    ``off_free_log_p`` on the others and off the map."""
    rc = world_to_cell(grid, x[:, :2])
    h, w = free.shape
    inside = (rc[:, 0] >= 0) & (rc[:, 0] < h) & (rc[:, 1] >= 0) & (rc[:, 1] < w)
    on_free = inside & free[jnp.clip(rc[:, 0], 0, h - 1), jnp.clip(rc[:, 1], 0, w - 1)]
    return jnp.where(on_free, 0.0, jnp.float32(off_free_log_p))


@partial(jax.jit, static_argnums=(11,))
def _mcl(key, particles, u, z, sensor_model, noise, grid, extra, extra_data, propose,
         propose_data, config):
    steps, num = u.shape[0], particles.x.shape[0]
    smoothing = config.lag > 0
    injecting = config.inject != "none"
    proposing = propose is not None
    map_prior = grid is not None and config.off_free_log_p != 0.0
    free = free_mask(grid) if map_prior else None
    keys = jax.random.split(key, steps)

    def step(carry, inputs):
        parts, buffer, recovery = carry
        key_t, u_t, z_t, data_t, pdata_t = inputs
        k_motion, k_resample = jax.random.split(key_t)
        if injecting:  # the plain filter's draws stay as they were without recovery
            k_resample, k_pick, k_fresh = jax.random.split(k_resample, 3)
        x = sample_motion(k_motion, parts.x, u_t, noise)
        log_w = parts.log_w
        if proposing:
            k_prop, k_take = jax.random.split(jax.random.fold_in(key_t, PROPOSAL_KEY))
            proposal = propose(pdata_t, k_prop, x, log_w)
            take = jax.random.uniform(k_take, (num,)) < proposal.rate
            x = jnp.where(take[:, None], proposal.x, x)
            log_w = mixture_log_weights(log_w, take, proposal.log_w)
        lost = jnp.bool_(False)
        if map_prior:
            # the prediction p(x_t | z_1:t-1, m), normalized, so that the evidence below stays
            # that of the step's measurements, which augmented MCL's averages track
            log_w = log_w + map_log_prior(free, grid, x, config.off_free_log_p)
            log_on_free = jax.scipy.special.logsumexp(log_w)
            log_w = log_w - log_on_free
            if config.restart_lost:
                # no particle on a free cell: the weights sum to ~exp(off_free_log_p)
                lost = log_on_free < 0.5 * config.off_free_log_p
                k_lost = jax.random.fold_in(key_t, LOST_KEY)
                x, log_w = jax.lax.cond(
                    lost, lambda: (sample_free_poses(k_lost, grid, num),
                                   jnp.full((num,), -jnp.log(jnp.float32(num)))),
                    lambda: (x, log_w))
        log_w = log_w + scan_log_likelihood(sensor_model, z_t, x, log_w) + extra(data_t, x)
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
        if proposing:
            rate = rate + jnp.mean(take)
        rate = jnp.where(lost, 1.0, rate)
        out = (mean, delayed, n_eff, n_eff < threshold * num, log_evidence, rate)
        return (Particles(x_next, log_w_next), buffer, recovery), out

    buffer0 = smoother.init(config.lag, particles.x) if smoothing else None
    recovery0 = Recovery(jnp.float32(-jnp.inf), jnp.float32(-jnp.inf))
    (final, buffer, _), (mean, delayed, n_eff, resampled, log_ev, injected) = jax.lax.scan(
        step, (particles, buffer0, recovery0), (keys, u, z, extra_data, propose_data))
    smoothed = smoother.assemble(delayed, smoother.flush(buffer, final.log_w)) if smoothing else mean
    return final, MCLTrace(mean, smoothed, n_eff, resampled, log_ev, injected)
