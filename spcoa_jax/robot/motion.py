"""Odometry motion model p(x_t | x_{t-1}, u_t) (the paper's eq. 9): Probabilistic Robotics
tables 5.5 (density) and 5.6 (sampling).

A control is u = (δrot1, δtrans, δrot2): turn by δrot1, drive δtrans, turn by δrot2. The model
perturbs each of the three with zero-mean Gaussian noise whose *variances* b² are the second
arguments of the tables' ``prob(a, b²)`` / ``sample(b²)`` (squared form; some printings write
α1|δrot1| + α2 δtrans instead):

    var(δrot1)  = α1 δrot1² + α2 δtrans²
    var(δtrans) = α3 δtrans² + α4 (δrot1² + δrot2²)
    var(δrot2)  = α1 δrot2² + α2 δtrans²

Conventions, kept identical in sampling and density so that the density is exactly that of the
samples:

* The variances are computed from the odometry u (as table 5.6 does), not from the hypothesis.
* A rotation's magnitude in the variances is taken modulo the driving direction,
  min(|δrot|, π - |δrot|), so reversing (δrot1 ≈ ±π) is as certain as driving forward
  (a deviation from the book, as in ROS amcl).
* A variance floor MIN_VARIANCE keeps the density finite when the robot stands still.
* Odometry translations below ``min_trans`` are rotation-only, u = (0, 0, Δθ): the direction of
  a near-zero displacement is noise, and taking it as δrot1 would put up to π of spurious
  rotation into the variances.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from spcoa_jax.errors import SpcoaError

MIN_VARIANCE = 1e-8
"""Floor on each increment's noise variance (σ = 0.1 mm, 0.1 mrad)."""

MIN_JACOBIAN_TRANS = 1e-6
"""Below this distance (m) the density's 1/δtrans Jacobian is capped, keeping it finite at x' = x."""


class OdometryNoise(NamedTuple):
    """alpha: float32 [4], (α1, α2, α3, α4) of tables 5.5/5.6: rotation noise per rotation²,
    rotation per translation², translation per translation², translation per rotation²."""

    alpha: jnp.ndarray


def make_noise(alpha1: float, alpha2: float, alpha3: float, alpha4: float) -> OdometryNoise:
    """Noise parameters in the book's order."""
    return OdometryNoise(jnp.asarray([alpha1, alpha2, alpha3, alpha4], jnp.float32))


def wrap_angle(a: jnp.ndarray) -> jnp.ndarray:
    """Angle in [-π, π]; exact for inputs already in range."""
    return a - 2 * jnp.pi * jnp.round(a / (2 * jnp.pi))


def _increments(x_old: jnp.ndarray, x_new: jnp.ndarray) -> jnp.ndarray:
    """Exact inverse of :func:`compose` with δtrans >= 0 (table 5.6, lines 2-4)."""
    d = x_new[..., :2] - x_old[..., :2]
    trans = jnp.hypot(d[..., 0], d[..., 1])
    rot1 = wrap_angle(jnp.arctan2(d[..., 1], d[..., 0]) - x_old[..., 2])
    rot2 = wrap_angle(x_new[..., 2] - x_old[..., 2] - rot1)
    return jnp.stack([rot1, trans, rot2], axis=-1)


def odometry_increments(odom_poses: jnp.ndarray, min_trans: float = 1e-4) -> jnp.ndarray:
    """Controls u [T, 3] = (δrot1, δtrans, δrot2) between consecutive odometry poses [T+1, 3].

    Steps that translate less than ``min_trans`` metres are rotation-only, (0, 0, Δθ).
    """
    odom_poses = jnp.asarray(odom_poses)
    if odom_poses.ndim != 2 or odom_poses.shape[1] != 3 or odom_poses.shape[0] < 2:
        raise SpcoaError(f"expected poses of shape [T+1, 3] with T >= 1, got {odom_poses.shape}",
                         key="odom_poses")
    u = _increments(odom_poses[:-1], odom_poses[1:])
    turn = wrap_angle(odom_poses[1:, 2] - odom_poses[:-1, 2])
    spin = jnp.stack([jnp.zeros_like(turn), jnp.zeros_like(turn), turn], -1)
    return jnp.where((u[:, 1] < min_trans)[:, None], spin, u)


def compose(x: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
    """Pose x' [..., 3] reached from x [..., 3] by control u [..., 3] (table 5.6, lines 8-10)."""
    heading = x[..., 2] + u[..., 0]
    return jnp.stack([
        x[..., 0] + u[..., 1] * jnp.cos(heading),
        x[..., 1] + u[..., 1] * jnp.sin(heading),
        wrap_angle(heading + u[..., 2]),
    ], axis=-1)


def noise_std(u: jnp.ndarray, noise: OdometryNoise) -> jnp.ndarray:
    """Standard deviations [..., 3] of the three increments' noise for control u [..., 3]."""
    a1, a2, a3, a4 = noise.alpha

    def turn2(a):
        a = jnp.abs(wrap_angle(a))
        return jnp.minimum(a, jnp.pi - a) ** 2

    rot1, trans, rot2 = turn2(u[..., 0]), u[..., 1] ** 2, turn2(u[..., 2])
    var = jnp.stack([a1 * rot1 + a2 * trans, a3 * trans + a4 * (rot1 + rot2), a1 * rot2 + a2 * trans], -1)
    return jnp.sqrt(var + MIN_VARIANCE)


def _perturb(key: jax.Array, u: jnp.ndarray, noise: OdometryNoise, shape: tuple[int, ...]) -> jnp.ndarray:
    """Noisy increments û = u + ε, ε ~ N(0, var(u)) (table 5.6, lines 5-7), of the given shape."""
    return u + noise_std(u, noise) * jax.random.normal(key, shape, u.dtype)


def sample_motion(key: jax.Array, x: jnp.ndarray, u: jnp.ndarray, noise: OdometryNoise) -> jnp.ndarray:
    """x_t ~ p(x_t | x_{t-1}, u_t) for every particle x [M, 3] (or [..., 3]) under one control u [3]."""
    u = jnp.asarray(u, x.dtype)
    return compose(x, _perturb(key, u, noise, x.shape))


def add_odometry_noise(key: jax.Array, u_true: jnp.ndarray, noise: OdometryNoise) -> jnp.ndarray:
    """Odometry readings u [T, 3] of a robot whose true increments are ``u_true`` [T, 3].

    Each step's increments get the sampling model's noise (independent across steps); the turns
    are wrapped to [-π, π]. The noisy δtrans may be negative (slip while turning in place).
    """
    u = _perturb(key, u_true, noise, u_true.shape)
    return u.at[..., 0].set(wrap_angle(u[..., 0])).at[..., 2].set(wrap_angle(u[..., 2]))


def _log_normal(r: jnp.ndarray, std: jnp.ndarray) -> jnp.ndarray:
    return -0.5 * (r / std) ** 2 - jnp.log(std) - 0.5 * jnp.log(2 * jnp.pi)


def motion_log_density(x_new: jnp.ndarray, x_old: jnp.ndarray, u: jnp.ndarray,
                       noise: OdometryNoise) -> jnp.ndarray:
    """log p(x_new | x_old, u) [...] (table 5.5 in log-space), a density over (x, y, θ) in m, m, rad.

    Table 5.5 scores the increments' residuals; the density of the pose also carries the
    Jacobian 1/δtrans of (δrot1, δtrans) -> (x, y), and sums the two increment triples that reach
    the same pose, (δrot1, δtrans, δrot2) and (δrot1 + π, -δtrans, δrot2 - π), since a sampled
    δtrans can be negative. Angle residuals are wrapped to [-π, π] (the other 2π aliases add
    terms of order exp(-π²/2σ²), negligible for σ < 1 rad).
    """
    u = jnp.asarray(u, x_new.dtype)
    std = noise_std(u, noise)
    hyp = _increments(x_old, x_new)
    shift = jnp.asarray([jnp.pi, 0.0, -jnp.pi], x_new.dtype)
    flip = jnp.asarray([1.0, -1.0, 1.0], x_new.dtype)

    def log_p(h):
        r = u - h
        r = r.at[..., 0].set(wrap_angle(r[..., 0])).at[..., 2].set(wrap_angle(r[..., 2]))
        return jnp.sum(_log_normal(r, std), axis=-1)

    log_jacobian = jnp.log(jnp.maximum(hyp[..., 1], MIN_JACOBIAN_TRANS))
    return jnp.logaddexp(log_p(hyp), log_p(hyp * flip + shift)) - log_jacobian
