"""Calibration: fit the sensor model p(z_t | x_t) (eq. 8) and the motion model p(x_t | x_{t-1},
u_t) (eq. 9) to a stream whose poses are known, by gradient ascent (Adam) on the log-likelihood.

Every parameter is optimized unconstrained: the mixture weights (z_hit, z_rand, z_max) as a
softmax, σ_hit and the α's as logs, the beam geometry as (field of view, centre angle, forward
sensor offset) mapped onto the beam angles of the initial sensor (its spacing and beam order are
kept, only stretched and turned).

Sensor. The likelihood field MCL uses (:func:`~spcoa_jax.robot.sensor.likelihood_field`) looks
the endpoint up in a cell table, which is piecewise constant in pose and geometry: its gradient
with respect to the beam angles is zero. The fit therefore scores the *same* model with the
endpoint's distance read by bilinear interpolation of the same boundary-distance field between
cell centres; the table value is the interpolant at the centre of each cell, so the two models
agree up to the sub-cell position of the endpoint, and the before/after values of the table model
are reported beside the fitted ones.

With short readings (:class:`~spcoa_jax.robot.sensor.ShortReadings`, ``--short``) the weight
z_short and rate λ_short of the short component are fitted too; its expected ranges are cast
exactly at the scan poses and the current geometry, without a gradient (the cast range is
piecewise constant in the geometry, as the table is), so the field term alone moves the geometry.

Motion. With exact poses at every step (a built-in world), the fit maximizes
Σ_t log p(x_t | x_{t-1}, u_t, α), scored as the odometry's likelihood given the known motion
(:func:`increment_log_likelihood` says why that and not :func:`motion_log_density`). SIGVerseV2's
poses are exact only at the teaching steps (in between they are the odometry's own path turned
onto the next teaching, so the per-step residuals are that turn spread evenly, about 1/n of the
odometry's real drift over a gap of n steps: fitting them underestimates α by about n).
There :func:`fit_motion_segments` scores each gap between consecutive known poses as a whole:
the position the odometry predicts from the first known pose misses the second by the drift
accumulated over the gap, which to first order in the noise is Gaussian with covariance
Σ_j J_j diag(var_j(α)) J_jᵀ, the per-step increment variances pushed through the Jacobian of the
gap's end position. Only positions are scored: SIGVerseV2 stores no heading. The heading at a
gap's start is taken as exact; the loader's is the odometry's turned by the gap before it (the
heading drift accumulated up to that teaching), so that earlier drift is not counted again as
this gap's. (History: docs/log.md.)
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from spcoa_jax.errors import SpcoaError
from spcoa_jax.localize.log_run import log_geometry
from spcoa_jax.localize.presets import LASER_LOG, SIGVERSE_V2
from spcoa_jax.localize.problem import field_params
from spcoa_jax.logs.laser_log import MIN_TRANS as MIN_TRANS_LOG
from spcoa_jax.robot.grid import OccupancyGrid
from spcoa_jax.robot.motion import (
    OdometryNoise,
    compose,
    make_noise,
    noise_std,
    odometry_increments,
    wrap_angle,
)
from spcoa_jax.robot.sensor import (
    LikelihoodFieldParams,
    RangeSensor,
    ShortParams,
    boundary_distance,
    likelihood_field,
    likelihood_field_params,
    mix_short,
    ray_caster,
    short_params,
)
from spcoa_jax.world.scenario import make_trial
from spcoa_jax.world.sigverse import MIN_TRANS
from spcoa_jax.world.spcodataset import SpCoData, load_spcodataset
from spcoa_jax.world.stream import Stream

SUPERSAMPLE = 2
"""Fine cells per map cell of the distance field (as :func:`likelihood_field`'s default)."""
MAX_DIST = 2.0
"""Cap on the boundary distance (m) and its value off the map (as :func:`likelihood_field`)."""
POSITION_JITTER = 1e-6
"""Variance (m²) added to a gap's drift covariance: keeps it invertible on gaps with no motion."""


# ----------------------------------------------------------------------------------------------
# Sensor


class SensorFit(NamedTuple):
    """Unconstrained sensor parameters: mixture logits [3] (hit, rand, max), log σ_hit, field of
    view (rad, first to last beam), centre angle (rad) and forward sensor offset (m)."""

    logits: jnp.ndarray
    log_sigma: jnp.ndarray
    fov: jnp.ndarray
    centre: jnp.ndarray
    offset_x: jnp.ndarray


def _geometry(sensor: RangeSensor):
    """The initial sensor's field of view, centre angle and unit beam pattern (angle = centre +
    fov · unit)."""
    fov = jnp.abs(sensor.angles[-1] - sensor.angles[0])
    centre = 0.5 * (sensor.angles[0] + sensor.angles[-1])
    return fov, centre, (sensor.angles - centre) / fov


def _to_fit(params: LikelihoodFieldParams, sensor: RangeSensor) -> SensorFit:
    fov, centre, _ = _geometry(sensor)
    weights = jnp.stack([params.z_hit, params.z_rand, params.z_max])
    return SensorFit(jnp.log(weights / jnp.sum(weights)), jnp.log(params.sigma_hit), fov, centre,
                     sensor.offset[0])


def _from_fit(fit: SensorFit, sensor: RangeSensor):
    _, _, unit = _geometry(sensor)
    z_hit, z_rand, z_max = jax.nn.softmax(fit.logits)
    params = LikelihoodFieldParams(z_hit, z_rand, z_max, jnp.exp(fit.log_sigma))
    geometry = RangeSensor(fit.centre + fit.fov * unit, sensor.max_range,
                           sensor.offset.at[0].set(fit.offset_x))
    return params, geometry


def _bilinear(table: jnp.ndarray, col: jnp.ndarray, row: jnp.ndarray) -> jnp.ndarray:
    """``table`` interpolated at continuous (col, row) in cell-centre units; clamped at the edge."""
    h, w = table.shape
    col = jnp.clip(col, 0.0, w - 1.0)
    row = jnp.clip(row, 0.0, h - 1.0)
    c0 = jnp.minimum(jnp.floor(col), w - 2.0)
    r0 = jnp.minimum(jnp.floor(row), h - 2.0)
    fc, fr = col - c0, row - r0
    i = r0.astype(jnp.int32) * w + c0.astype(jnp.int32)
    flat = table.reshape(-1)
    top = flat[i] * (1 - fc) + flat[i + 1] * fc
    bottom = flat[i + w] * (1 - fc) + flat[i + w + 1] * fc
    return top * (1 - fr) + bottom * fr


def smooth_log_likelihood(distance: jnp.ndarray, grid: OccupancyGrid, params: LikelihoodFieldParams,
                          sensor: RangeSensor, z: jnp.ndarray, x: jnp.ndarray,
                          supersample: int = SUPERSAMPLE) -> jnp.ndarray:
    """Per-beam log p(z_tb | x_t) [T, B] of the likelihood field with bilinear distances.

    distance: :func:`boundary_distance` of ``grid``; z [T, B] ranges, x [T, 3] poses.
    """
    z_hit, z_rand, z_max = jax.nn.softmax(jnp.log(jnp.stack([params.z_hit, params.z_rand,
                                                             params.z_max])))
    sigma = params.sigma_hit
    c, s = jnp.cos(x[:, 2:3]), jnp.sin(x[:, 2:3])
    sx = x[:, 0:1] + c * sensor.offset[0] - s * sensor.offset[1]
    sy = x[:, 1:2] + s * sensor.offset[0] + c * sensor.offset[1]
    heading = x[:, 2:3] + sensor.angles[None]
    ex, ey = sx + z * jnp.cos(heading), sy + z * jnp.sin(heading)
    inv = supersample / grid.resolution
    # +1 for the table's border, -0.5 because table values sit at fine-cell centres.
    d = _bilinear(distance, (ex - grid.origin[0]) * inv + 0.5, (ey - grid.origin[1]) * inv + 0.5)
    log_hit = jnp.log(z_hit) - 0.5 * (d / sigma) ** 2 - jnp.log(sigma * jnp.sqrt(2 * jnp.pi))
    log_p = jnp.logaddexp(log_hit, jnp.log(z_rand / sensor.max_range))
    return jnp.where(z >= sensor.max_range, jnp.log(z_max), log_p)


@partial(jax.jit, static_argnames=("steps",))
def fit_sensor(grid: OccupancyGrid, z: jnp.ndarray, x: jnp.ndarray, sensor: RangeSensor,
               init: LikelihoodFieldParams, steps: int = 500, learning_rate: float = 0.02):
    """Fit the likelihood field's parameters and the beam geometry to scans at known poses.

    Args:
      grid: the map; z [T, B] ranges; x [T, 3] the poses of the scans.
      sensor: initial geometry (its beam pattern is kept, only stretched, turned and shifted).
      init: initial parameters; steps: Adam steps (cosine-decayed learning rate).
    Returns:
      (params, sensor, log_lik_before, log_lik_after): the fitted ``LikelihoodFieldParams``
      (weights normalized) and ``RangeSensor``, and the mean per-beam log-likelihood of the
      smoothed model before and after.
    """
    params, _, geometry, before, after = _fit_sensor(grid, z, x, sensor, init, None, steps,
                                                     learning_rate)
    return params, geometry, before, after


@partial(jax.jit, static_argnames=("steps",))
def fit_short_sensor(grid: OccupancyGrid, z: jnp.ndarray, x: jnp.ndarray, sensor: RangeSensor,
                     init: LikelihoodFieldParams, short: ShortParams, steps: int = 500,
                     learning_rate: float = 0.02):
    """:func:`fit_sensor` for the likelihood field with short readings (:class:`ShortReadings`):
    z_short and λ_short are fitted with the rest. The expected ranges z* are cast exactly at the
    current geometry; they enter without a gradient (the field term carries the geometry's).

    Returns:
      (params, short, sensor, log_lik_before, log_lik_after).
    """
    return _fit_sensor(grid, z, x, sensor, init, short, steps, learning_rate)


class ShortFit(NamedTuple):
    """Unconstrained short-reading parameters: logit of z_short and log λ_short."""

    logit: jnp.ndarray
    log_lambda: jnp.ndarray


def _fit_sensor(grid, z, x, sensor, init, short, steps, learning_rate):
    """The sensor fit, with the short-reading component when ``short`` (its start) is given."""
    distance = boundary_distance(grid)
    caster = ray_caster(grid)

    def unpack(fit):
        params, geometry = _from_fit(fit[0], sensor)
        if short is None:
            return params, None, geometry
        return params, short._replace(z_short=jax.nn.sigmoid(fit[1].logit),
                                      lambda_short=jnp.exp(fit[1].log_lambda)), geometry

    def loss(fit):
        params, short_p, geometry = unpack(fit)
        log_p = smooth_log_likelihood(distance, grid, params, geometry, z, x)
        if short_p is not None:
            expected = caster.expected_ranges(jax.lax.stop_gradient(geometry), x)
            log_p = mix_short(log_p, z, expected, short_p, sensor.max_range)
        return -jnp.mean(log_p)

    start = (_to_fit(init, sensor),
             None if short is None else ShortFit(jnp.log(short.z_short) - jnp.log1p(-short.z_short),
                                                 jnp.log(short.lambda_short)))
    fit = _adam(loss, start, steps, learning_rate)
    return (*unpack(fit), -loss(start), -loss(fit))


def table_log_likelihood(grid: OccupancyGrid, sensor: RangeSensor, params: LikelihoodFieldParams,
                         z: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
    """Mean per-beam log-likelihood of scans z [T, B] at poses x [T, 3] under MCL's table model."""
    model = likelihood_field(grid, sensor, params)
    return jnp.mean(jax.vmap(lambda zt, xt: model.log_likelihood(zt, xt[None])[0])(z, x)) / z.shape[1]


# ----------------------------------------------------------------------------------------------
# Motion


def _adam(loss, start, steps: int, learning_rate: float):
    """Minimize ``loss`` from ``start`` (a PyTree) by ``steps`` Adam steps in one ``fori_loop``."""
    optimizer = optax.adam(optax.cosine_decay_schedule(learning_rate, steps, alpha=0.01))
    grad = jax.grad(loss)

    def step(_, carry):
        params, state = carry
        updates, state = optimizer.update(grad(params), state, params)
        return optax.apply_updates(params, updates), state

    params, _ = jax.lax.fori_loop(0, steps, step, (start, optimizer.init(start)))
    return params


def _noise(log_alpha):
    return OdometryNoise(jnp.exp(log_alpha))


class MotionFit(NamedTuple):
    """A motion fit: the fitted noise, the mean log-likelihood per pair (or gap) before and
    after, and the standard errors [4] of α from the observed information at the optimum."""

    noise: OdometryNoise
    log_lik_before: jnp.ndarray
    log_lik_after: jnp.ndarray
    stderr: jnp.ndarray


def _fit_alpha(log_lik, init: OdometryNoise, steps: int, learning_rate: float) -> MotionFit:
    """Maximize the mean of ``log_lik(noise) [N]`` over log α; standard errors by the delta method
    from the Hessian of the summed log-likelihood in log α (better conditioned than in α)."""
    def loss(log_alpha):
        return -jnp.mean(log_lik(_noise(log_alpha)))

    start = jnp.log(init.alpha)
    log_alpha = _adam(loss, start, steps, learning_rate)
    n = log_lik(_noise(log_alpha)).shape[0]
    information = n * jax.hessian(loss)(log_alpha)
    stderr = jnp.exp(log_alpha) * jnp.sqrt(jnp.diag(jnp.linalg.inv(information)))
    return MotionFit(_noise(log_alpha), -loss(start), -loss(log_alpha), stderr)


def increment_log_likelihood(x_old: jnp.ndarray, u: jnp.ndarray, x_new: jnp.ndarray,
                             noise: OdometryNoise, min_trans: float = 1e-4) -> jnp.ndarray:
    """log p(u_n | û_n, α) [N]: the odometry u_n given the known increments û_n (x_old_n → x_new_n).

    The residuals u - û are table 5.5's, with its variances α1 δ̂rot1² + α2 δ̂trans², ... of the
    known motion û: that is how odometry noise arises (and how the built-in worlds draw it,
    :func:`add_odometry_noise`). The filter's :func:`motion_log_density` takes the variances from
    u instead, as the sampler must; scoring with those makes a step's variance depend on its own
    residual (a straight step whose odometry reads a turn ε gets rotation variance α1 ε²), which
    drags α1 towards 1. Up to that choice
    this is log p(x_new | x_old, u, α) without its Jacobian (which does not depend on α) and
    without the δtrans < 0 alias (negligible once the robot moves more than a few σ). Known
    motions below ``min_trans`` are rotation-only, as :func:`odometry_increments` makes the
    stream's: a robot turning in place has no direction of displacement.
    """
    known = jax.vmap(lambda a, b: odometry_increments(jnp.stack([a, b]), min_trans)[0])(x_old, x_new)
    r = u - known
    r = r.at[:, 0].set(wrap_angle(r[:, 0])).at[:, 2].set(wrap_angle(r[:, 2]))
    return jnp.sum(jax.scipy.stats.norm.logpdf(r, scale=noise_std(known, noise)), axis=-1)


@partial(jax.jit, static_argnames=("steps", "min_trans"))
def fit_motion(x_old: jnp.ndarray, u: jnp.ndarray, x_new: jnp.ndarray, init: OdometryNoise,
               steps: int = 500, learning_rate: float = 0.05, min_trans: float = 1e-4):
    """Fit α to known pose pairs (eq. 9's noise): maximize :func:`increment_log_likelihood`.

    Args:
      x_old, u, x_new: [N, 3] poses before, odometry increments, poses after.
      min_trans: the stream's rotation-only threshold (that of its ``odometry_increments``).
    Returns:
      ``MotionFit`` (log-likelihoods per pair).
    """
    return _fit_alpha(lambda noise: increment_log_likelihood(x_old, u, x_new, noise, min_trans),
                      init, steps, learning_rate)


def _drift_terms(u: jnp.ndarray, x: jnp.ndarray, x0: jnp.ndarray, known: jnp.ndarray):
    """What the gap likelihood needs besides α: each gap's residual [K-1, 2] in the odometry frame,
    the per-step outer products J Jᵀ [T, 3, 2, 2] of the end-position Jacobians and each step's
    gap (K-1 for steps outside every gap)."""
    def integrate(pose, ut):
        new = compose(pose, ut)
        return new, new

    _, odom = jax.lax.scan(integrate, x0, u)
    before = jnp.concatenate([x0[None], odom[:-1]])
    t = jnp.arange(u.shape[0])
    # step t moves from pose t-1 to pose t, so it belongs to the gap whose end is the first
    # known step at or after it, if a known step lies strictly before it
    gap = jnp.searchsorted(known, t, side="left") - 1
    gap = jnp.where((gap >= 0) & (gap < known.shape[0] - 1), gap, known.shape[0] - 1)
    end = odom[known[jnp.minimum(gap + 1, known.shape[0] - 1)], :2]
    perp = lambda v: jnp.stack([-v[..., 1], v[..., 0]], -1)  # noqa: E731  (dP/dθ: rotate by 90°)
    heading = before[:, 2] + u[:, 0]
    jac = jnp.stack([perp(end - before[:, :2]), jnp.stack([jnp.cos(heading), jnp.sin(heading)], -1),
                     perp(end - odom[:, :2])], 1)
    outer = jac[..., :, None] * jac[..., None, :]
    a, b = known[:-1], known[1:]
    # odometry displacement over the gap vs the known one, both in the odometry frame at the
    # gap's start (the known heading there is taken as exact)
    turn = odom[a, 2] - x[a, 2]
    c, s = jnp.cos(turn), jnp.sin(turn)
    d = x[b, :2] - x[a, :2]
    d_odom = jnp.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], -1)
    return d_odom - (odom[b, :2] - odom[a, :2]), outer, gap


def segment_log_likelihood(u, outer, gap, residual, noise: OdometryNoise) -> jnp.ndarray:
    """log N(residual_k; 0, Σ_k(α)) [K-1] of each gap's drift (see the module docstring)."""
    var = noise_std(u, noise) ** 2
    per_step = jnp.einsum("tc,tcij->tij", var, outer)
    cov = jax.ops.segment_sum(per_step, gap, num_segments=residual.shape[0] + 1)[:-1]
    cov = cov + POSITION_JITTER * jnp.eye(2)
    det = cov[:, 0, 0] * cov[:, 1, 1] - cov[:, 0, 1] * cov[:, 1, 0]
    r0, r1 = residual[:, 0], residual[:, 1]
    quad = (cov[:, 1, 1] * r0 ** 2 - 2 * cov[:, 0, 1] * r0 * r1 + cov[:, 0, 0] * r1 ** 2) / det
    return -0.5 * quad - 0.5 * jnp.log(det) - jnp.log(2 * jnp.pi)


@partial(jax.jit, static_argnames=("steps",))
def fit_motion_segments(u: jnp.ndarray, x: jnp.ndarray, x0: jnp.ndarray, known: jnp.ndarray,
                        init: OdometryNoise, steps: int = 500, learning_rate: float = 0.05):
    """Fit α to a stream whose positions are known only at some steps.

    Args:
      u [T, 3]: odometry increments; x [T, 3]: poses after each u (positions used at ``known``,
        headings at ``known`` taken as exact); x0 [3]: pose before u[0];
      known: int [K], sorted stream steps with a known position.
    Returns:
      ``MotionFit`` (log-densities per gap, of its K-1 drift residuals).
    """
    residual, outer, gap = _drift_terms(u, x, x0, known)
    return _fit_alpha(lambda noise: segment_log_likelihood(u, outer, gap, residual, noise),
                      init, steps, learning_rate)


# ----------------------------------------------------------------------------------------------
# Calibration of a source

INIT_NOISE = (0.1, 0.1, 0.1, 0.1)
"""Starting α of the motion fits: larger than any of the project's values, on purpose."""


class CalibrationData(NamedTuple):
    """What a calibration fits to: the map, the initial sensor and field parameters, the stream,
    the steps whose poses are exact (None: every step's) and the stream's rotation-only
    threshold (that of its ``odometry_increments``)."""

    grid: OccupancyGrid
    sensor: RangeSensor
    init: LikelihoodFieldParams
    stream: Stream
    known: np.ndarray | None
    min_trans: float


def world_calibration_data(world: str, seed: int = 0) -> CalibrationData:
    """Teaching run ``seed`` of a built-in world: exact poses at every step."""
    trial = make_trial(world, seed)
    return CalibrationData(trial.grid, trial.sensor, likelihood_field_params(), trial.stream,
                           None, 1e-4)


def dataset_calibration_data(path, track: bool = False,
                             data: SpCoData | None = None) -> CalibrationData:
    """The stream of the SpCoDataset folder ``path`` (SIGVerseV2's; ``data``: the folder already
    loaded), from the preset's field parameters: poses exact at the teaching steps, or with
    ``track`` the interpolated track at every step (biased, see the module docstring)."""
    data = load_spcodataset(path) if data is None else data
    if data.stream is None or data.teach_steps is None:
        raise SpcoaError("expected stream_data/ and teaching steps to calibrate on", path=path)
    known = None if track else np.unique(np.asarray(data.teach_steps))
    return CalibrationData(data.grid, data.sensor, field_params(SIGVERSE_V2.likelihood_field),
                           data.stream, known, MIN_TRANS)


def log_calibration_data(log, grid: OccupancyGrid) -> CalibrationData:
    """A laser log (:class:`~spcoa_jax.logs.laser_log.LaserLog`) on ``grid``, from the log
    preset's field: its reference poses taken as exact at every scan, the beams MCL weights."""
    sensor, stream = log_geometry(log)
    return CalibrationData(grid, sensor, field_params(LASER_LOG.likelihood_field), stream, None,
                           MIN_TRANS_LOG)


def calibrate(data: CalibrationData, *, steps: int = 500, scans: int = 1000,
              fov_deg: float | None = None, short: bool = False, range_bias: float = 0.0) -> dict:
    """Fit the sensor and motion models to ``data`` → the fitted values and the log-likelihoods
    before and after, as ``spcoa calibrate`` prints them.

    The sensor fit uses the known steps, or ``scans`` steps spread evenly over a stream known at
    every step; the motion fit the pairs of consecutive steps, or the gaps between known steps.
    ``fov_deg`` sets the initial field of view; ``short`` fits the likelihood field with short
    readings, ending them ``range_bias`` m past the cast range (not fitted)."""
    grid, sensor, init, stream, known, min_trans = data
    if fov_deg is not None:
        _, centre, unit = _geometry(sensor)
        sensor = sensor._replace(angles=centre + np.deg2rad(fov_deg) * unit)
    T = stream.u.shape[0]
    chosen = known if known is not None else np.unique(np.linspace(0, T - 1, min(scans, T)).astype(int))
    z, x = stream.z[chosen], stream.x_true[chosen]
    short_data = {}
    if short:
        params, fitted_short, fitted, before, after = fit_short_sensor(
            grid, z, x, sensor, init, short_params(range_bias=range_bias), steps=steps)
        short_data = {"z_short": float(fitted_short.z_short),
                      "lambda_short": float(fitted_short.lambda_short),
                      "range_bias": float(fitted_short.range_bias)}
    else:
        params, fitted, before, after = fit_sensor(grid, z, x, sensor, init, steps=steps)
    noise0 = make_noise(*INIT_NOISE)
    if known is None:
        x_old = jnp.concatenate([stream.x0[None], stream.x_true[:-1]])
        motion = fit_motion(x_old, stream.u, stream.x_true, noise0, steps=steps,
                            min_trans=min_trans)
        motion_data = {"motion_fit": "per step", "motion_pairs": int(T)}
    else:
        motion = fit_motion_segments(stream.u, stream.x_true, stream.x0, jnp.asarray(known),
                                     noise0, steps=steps)
        motion_data = {"motion_fit": "gaps between known positions", "motion_pairs": int(len(known) - 1)}
    z_hit, z_rand, z_max, sigma = (float(v) for v in params)
    fov, centre, _ = _geometry(fitted)
    return {
        "scans": int(len(chosen)), "beams": int(z.shape[1]),
        "z_hit": z_hit, "z_rand": z_rand, "z_max": z_max, "sigma_hit": sigma, **short_data,
        "fov_deg": float(np.rad2deg(fov)), "angle_offset_deg": float(np.rad2deg(centre)),
        "sensor_offset_x_m": float(fitted.offset[0]),
        **{f"alpha{i + 1}": float(a) for i, a in enumerate(motion.noise.alpha)},
        "alpha_stderr": [float(e) for e in motion.stderr],
        "sensor_log_lik_per_beam_before": float(before), "sensor_log_lik_per_beam_after": float(after),
        "table_log_lik_per_beam_before": float(table_log_likelihood(grid, sensor, init, z, x)),
        "table_log_lik_per_beam_after": float(table_log_likelihood(grid, fitted, params, z, x)),
        **motion_data,
        "motion_log_lik_before": float(motion.log_lik_before),
        "motion_log_lik_after": float(motion.log_lik_after),
    }
