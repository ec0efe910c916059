"""Odometry motion model: samples follow the density (KS per increment, chi-square of 2-D
histograms against the numerically integrated density), increments and compose invert each
other, angles wrap, and the density stays finite where the model degenerates."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from spcoa_jax.errors import SpcoaError
from spcoa_jax.robot.motion import (
    MIN_VARIANCE,
    add_odometry_noise,
    compose,
    make_noise,
    motion_log_density,
    odometry_increments,
    sample_motion,
    wrap_angle,
)


def _wrap(a):
    return np.angle(np.exp(1j * np.asarray(a, np.float64)))


def _book_std(u, alpha):
    """Oracle: the increments' noise std, variances as in tables 5.5/5.6, turns taken modulo
    the driving direction, plus the variance floor."""
    a1, a2, a3, a4 = alpha
    turn = lambda r: min(abs(_wrap(r)), np.pi - abs(_wrap(r))) ** 2  # noqa: E731
    r1, t2, r2 = turn(u[0]), u[1] ** 2, turn(u[2])
    var = np.array([a1 * r1 + a2 * t2, a3 * t2 + a4 * (r1 + r2), a1 * r2 + a2 * t2])
    return np.sqrt(var + MIN_VARIANCE)


def _recover(x_old, x_new):
    """Oracle inverse of compose in float64 (δtrans >= 0)."""
    x_old, x_new = np.asarray(x_old, np.float64), np.asarray(x_new, np.float64)
    d = x_new[..., :2] - x_old[..., :2]
    rot1 = _wrap(np.arctan2(d[..., 1], d[..., 0]) - x_old[..., 2])
    return np.stack([rot1, np.hypot(d[..., 0], d[..., 1]), _wrap(x_new[..., 2] - x_old[..., 2] - rot1)], -1)


ALPHA = (0.02, 0.01, 0.02, 0.01)


@pytest.mark.parametrize("u", [(0.4, 1.0, -0.3), (np.pi, 0.8, -np.pi + 0.2), (-2.0, 1.5, 2.5)],
                         ids=["forward", "reversing", "sharp-turns"])
def test_sampled_increments_follow_the_density_gaussians(u):
    x_old = np.array([1.0, -2.0, 2.8])
    n = 4000
    x = jnp.broadcast_to(jnp.asarray(x_old, jnp.float32), (n, 3))
    samples = sample_motion(jax.random.key(0), x, jnp.asarray(u, jnp.float32), make_noise(*ALPHA))
    rec = _recover(x_old, samples)
    std = _book_std(u, ALPHA)
    for k in range(3):
        resid = rec[:, k] - u[k]
        if k != 1:
            resid = _wrap(resid)
        assert stats.kstest(resid, stats.norm(0, std[k]).cdf).pvalue > 1e-3, k


def _midpoints(lo, hi, n):
    h = (hi - lo) / n
    return lo + h * (np.arange(n) + 0.5), h


def _density_fn(x_old, u, noise):
    return jax.jit(lambda xn: jnp.exp(motion_log_density(xn, jnp.asarray(x_old, jnp.float32),
                                                         jnp.asarray(u, jnp.float32), noise)))


def test_histogram_matches_integrated_density():
    """Cartesian 5x5 bins around the mean displacement, plus everything outside."""
    x_old, u, noise = np.array([0.5, 0.2, -0.4]), (0.3, 1.0, 0.2), make_noise(0.1, 0.1, 0.1, 0.1)
    n = 20000
    x = jnp.broadcast_to(jnp.asarray(x_old, jnp.float32), (n, 3))
    s = np.asarray(sample_motion(jax.random.key(1), x, jnp.asarray(u, jnp.float32), noise), np.float64)
    head = x_old[2] + u[0]
    centre = x_old[:2] + u[1] * np.array([np.cos(head), np.sin(head)])
    edges_x = centre[0] + np.linspace(-0.5, 0.5, 6)
    edges_y = centre[1] + np.linspace(-0.5, 0.5, 6)
    observed, _, _ = np.histogram2d(s[:, 0], s[:, 1], [edges_x, edges_y])

    density = _density_fn(x_old, u, noise)
    theta, h_theta = _midpoints(-np.pi, np.pi, 96)  # periodic: the midpoint rule converges fast
    probs = np.zeros((5, 5))
    for i in range(5):
        xs, hx = _midpoints(edges_x[i], edges_x[i + 1], 12)
        for j in range(5):
            ys, hy = _midpoints(edges_y[j], edges_y[j + 1], 12)
            grid = np.stack(np.meshgrid(xs, ys, theta, indexing="ij"), -1).reshape(-1, 3)
            probs[i, j] = float(jnp.sum(density(jnp.asarray(grid, jnp.float32)))) * hx * hy * h_theta
    f_obs = np.append(observed.ravel(), n - observed.sum())
    f_exp = n * np.append(probs.ravel(), 1 - probs.sum())
    assert f_exp.min() > 5
    assert stats.chisquare(f_obs, f_exp).pvalue > 1e-3


def test_small_translation_density_counts_both_directions_and_integrates_to_one():
    """δtrans << its noise: a third of the samples move backwards. Polar bins around x_old
    (the polar area element cancels the density's 1/δtrans, so the quadrature is smooth)."""
    x_old, u, noise = np.array([-1.0, 3.0, 1.2]), (0.5, 0.05, 0.3), make_noise(0.1, 0.5, 0.5, 0.1)
    n = 20000
    x = jnp.broadcast_to(jnp.asarray(x_old, jnp.float32), (n, 3))
    s = np.asarray(sample_motion(jax.random.key(2), x, jnp.asarray(u, jnp.float32), noise), np.float64)
    d = s[:, :2] - x_old[:2]
    rho_edges = np.array([0.0, 0.05, 0.1, 0.2, 0.35, 1.6])
    phi_edges = np.linspace(-np.pi, np.pi, 9)
    observed, _, _ = np.histogram2d(np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0]),
                                    [rho_edges, phi_edges])
    assert observed.sum() == n

    density = _density_fn(x_old, u, noise)
    theta, h_theta = _midpoints(-np.pi, np.pi, 48)
    probs = np.zeros(observed.shape)
    for i in range(len(rho_edges) - 1):
        rho, h_rho = _midpoints(rho_edges[i], rho_edges[i + 1], 60)
        for j in range(len(phi_edges) - 1):
            phi, h_phi = _midpoints(phi_edges[j], phi_edges[j + 1], 24)
            r, p, t = (a.ravel() for a in np.meshgrid(rho, phi, theta, indexing="ij"))
            pose = np.stack([x_old[0] + r * np.cos(p), x_old[1] + r * np.sin(p), t], -1)
            vals = np.asarray(density(jnp.asarray(pose, jnp.float32)), np.float64)
            probs[i, j] = np.sum(vals * r) * h_rho * h_phi * h_theta
    assert probs.sum() == pytest.approx(1.0, abs=2e-3)
    assert stats.chisquare(observed.ravel(), n * probs.ravel() / probs.sum()).pvalue > 1e-3


def _trajectory():
    """Poses with forward, reversing, in-place turns, standing still and heading crossing ±π."""
    rng = np.random.default_rng(3)
    poses = [np.array([0.5, -1.0, 3.0])]
    for step in range(60):
        x, y, th = poses[-1]
        kind = step % 5
        if kind == 2:      # turn in place across ±π
            poses.append(np.array([x, y, _wrap(th + rng.uniform(-3, 3))]))
        elif kind == 4:    # stand still
            poses.append(poses[-1].copy())
        else:              # drive forward (kind 0, 1) or backward (kind 3), with a turn
            dist = rng.uniform(0.05, 1.0) * (-1 if kind == 3 else 1)
            head = th + rng.normal(0, 0.3)
            poses.append(np.array([x + dist * np.cos(head), y + dist * np.sin(head),
                                   _wrap(head + rng.normal(0, 0.5))]))
    return np.stack(poses)


def test_compose_inverts_odometry_increments():
    poses = _trajectory()
    u = odometry_increments(jnp.asarray(poses, jnp.float32))
    assert u.shape == (len(poses) - 1, 3) and u.dtype == jnp.float32

    def step(x, u_t):
        x = compose(x, u_t)
        return x, x

    _, rebuilt = jax.lax.scan(step, jnp.asarray(poses[0], jnp.float32), u)
    rebuilt = np.asarray(rebuilt, np.float64)
    np.testing.assert_allclose(rebuilt[:, :2], poses[1:, :2], atol=2e-5)
    np.testing.assert_allclose(_wrap(rebuilt[:, 2] - poses[1:, 2]), 0.0, atol=2e-5)
    # turning in place and standing still are rotation-only controls
    spins = np.flatnonzero(np.isin(np.arange(len(u)) % 5, [2, 4]))
    np.testing.assert_array_equal(np.asarray(u)[spins, :2], 0.0)
    np.testing.assert_allclose(np.asarray(u)[spins, 2], _wrap(np.diff(poses[:, 2])[spins]), atol=1e-6)


def test_angles_wrap():
    poses = _trajectory()
    u = np.asarray(odometry_increments(jnp.asarray(poses, jnp.float32)))
    assert np.all(np.abs(u[:, [0, 2]]) <= np.pi)
    x = compose(jnp.asarray([0.0, 0.0, 3.0]), jnp.asarray([0.2, 1.0, 0.3]))
    assert float(x[2]) == pytest.approx(_wrap(3.5), abs=1e-6)
    a = jnp.asarray([-7.0, -np.pi - 0.1, -1e-8, 0.0, 2.0, np.pi + 0.1, 10.0, 1e3], jnp.float32)
    # no better than the float32 input itself: a few ulps of |a|
    err = np.abs(_wrap(np.asarray(wrap_angle(a), np.float64) - np.asarray(a, np.float64)))
    assert np.all(err <= 2e-6 + 4 * np.spacing(np.abs(np.asarray(a))))
    assert np.all(np.abs(np.asarray(wrap_angle(a))) <= np.float32(np.pi))
    assert float(wrap_angle(jnp.float32(-1e-8))) == np.float32(-1e-8)


def test_density_is_finite_where_the_model_degenerates():
    x_old = jnp.asarray([[1.0, 2.0, 0.3]] * 4)
    x_new = jnp.asarray([[1.0, 2.0, 0.3], [1.0, 2.0, -2.0], [1.5, 2.0, 0.3], [30.0, -5.0, 3.1]])
    cases = [(jnp.zeros(3), make_noise(0, 0, 0, 0)),            # standing still, no noise
             (jnp.asarray([0.0, 0.0, 1.0]), make_noise(0.1, 0.1, 0.1, 0.1)),  # turn in place
             (jnp.asarray([np.pi, 1.0, -np.pi]), make_noise(0.1, 0.1, 0.1, 0.1))]  # reversing
    with jax.debug_nans(True):
        for u, noise in cases:
            lp = jax.jit(motion_log_density)(x_new, x_old, u, noise)
            assert lp.shape == (4,) and np.all(np.isfinite(np.asarray(lp)))


def test_add_odometry_noise_matches_the_sampling_noise():
    rng = np.random.default_rng(4)
    t = 3000
    u_true = np.stack([rng.uniform(-1, 1, t), rng.uniform(0, 1.5, t), rng.uniform(-1, 1, t)], -1)
    alpha = (0.1, 0.05, 0.1, 0.05)
    u_meas = np.asarray(add_odometry_noise(jax.random.key(5), jnp.asarray(u_true, jnp.float32),
                                           make_noise(*alpha)), np.float64)
    assert u_meas.shape == (t, 3) and np.all(np.abs(u_meas[:, [0, 2]]) <= np.pi)
    std = np.stack([_book_std(row, alpha) for row in u_true])
    resid = u_meas - u_true
    resid[:, [0, 2]] = _wrap(resid[:, [0, 2]])
    for k in range(3):
        assert stats.kstest(resid[:, k] / std[:, k], "norm").pvalue > 1e-3, k
    # steps are independent: the lag-1 correlation of the standardized noise is ~ N(0, 1/T)
    z = resid / std
    assert np.all(np.abs([np.corrcoef(z[1:, k], z[:-1, k])[0, 1] for k in range(3)]) < 4 / np.sqrt(t))


def test_sampling_is_jittable_and_vmaps_over_keys():
    x = jnp.zeros((16, 3))
    u, noise = jnp.asarray([0.1, 0.5, 0.0]), make_noise(0.1, 0.1, 0.1, 0.1)
    keys = jax.random.split(jax.random.key(6), 3)
    batched = jax.jit(jax.vmap(sample_motion, in_axes=(0, None, None, None)))(keys, x, u, noise)
    assert batched.shape == (3, 16, 3)
    np.testing.assert_allclose(batched[1], sample_motion(keys[1], x, u, noise), atol=1e-6)
    # particles get independent noise, chains get different noise
    assert len(np.unique(np.asarray(batched[0, :, 0]))) == 16
    assert not np.allclose(batched[0], batched[1])


@pytest.mark.parametrize("poses", [np.zeros(3), np.zeros((1, 3)), np.zeros((4, 2))],
                         ids=["1-D", "one pose", "no yaw"])
def test_odometry_increments_rejects_bad_shapes(poses):
    with pytest.raises(SpcoaError, match="odom_poses.*shape"):
        odometry_increments(poses)
