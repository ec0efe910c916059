"""Calibration recovers known parameters: the beam geometry and σ_hit of a built-in room trial
(scans drawn from the beam model, fitted with the likelihood field), α from odometry drawn by the
project's own noise model (Wald χ² test against the fit's observed information), and α from
gaps between sparse known positions (first-order model, looser)."""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from spcoa_jax.cli import calibrate
from spcoa_jax.localize.calibrate import (
    boundary_distance,
    fit_motion,
    fit_motion_segments,
    fit_sensor,
    fit_short_sensor,
    increment_log_likelihood,
    smooth_log_likelihood,
    table_log_likelihood,
)
from spcoa_jax.robot.motion import add_odometry_noise, compose, make_noise
from spcoa_jax.robot.sensor import (
    beam_params,
    likelihood_field_params,
    make_sensor,
    ray_caster,
    sample_beam_model,
    short_params,
)
from spcoa_jax.world.scenario import (
    DEFAULT_ODOMETRY_NOISE,
    DEFAULT_SCAN_NOISE,
    DEFAULT_SENSOR,
    make_trial,
)

INIT = make_noise(0.1, 0.1, 0.1, 0.1)
WALD_999 = stats.chi2(4).ppf(0.999)


@pytest.fixture(scope="module")
def room():
    return make_trial("room", 0)


@pytest.fixture(scope="module")
def scans(room):
    """100 scans spread over the run (6,400 beams) at their exact poses."""
    idx = np.linspace(0, room.stream.u.shape[0] - 1, 100).astype(int)
    return room.stream.z[idx], room.stream.x_true[idx]


def _wald(log_lik, alpha_hat, alpha_true):
    """(α̂ - α)ᵀ I (α̂ - α) in log α, I the observed information of the summed log-likelihood."""
    total = lambda la: jnp.sum(log_lik(make_noise(*jnp.exp(la))))  # noqa: E731
    la = jnp.log(alpha_hat)
    information = -np.asarray(jax.jit(jax.hessian(total))(la), np.float64)
    d = np.asarray(la, np.float64) - np.log(alpha_true)
    return float(d @ information @ d), np.sqrt(np.diag(np.linalg.inv(information)))


def test_sensor_fit_corrects_a_wrong_field_of_view(room, scans):
    z, x = scans
    wrong = make_sensor(DEFAULT_SENSOR["beams"], fov=np.deg2rad(90.0), max_range=DEFAULT_SENSOR["max_range"])
    init = likelihood_field_params()
    params, sensor, before, after = fit_sensor(room.grid, z, x, wrong, init, steps=300)
    fov = np.rad2deg(abs(float(sensor.angles[-1] - sensor.angles[0])))
    centre = np.rad2deg(float(sensor.angles[0] + sensor.angles[-1]) / 2)
    # the scans have exact poses and 3 cm range noise, so the geometry is pinned far more tightly
    # than these bounds (a beam at 2 m moves 3.5 cm per degree)
    assert abs(fov - 120.0) < 1.0
    assert abs(centre) < 0.5
    assert abs(float(sensor.offset[0])) < 0.01
    # σ_hit: the beam model's 3 cm is along the beam; the field scores the distance to the nearest
    # boundary (shorter at oblique incidence), which its table never puts below one fine cell
    # (2.5 cm here) even on the boundary, so σ_hit lies between that floor and
    # sqrt(2.5² + 3²) = 3.9 cm, plus slack for the short and random readings that land near walls
    floor = float(room.grid.resolution) / 2
    sigma = DEFAULT_SCAN_NOISE["sigma_hit"]
    assert floor <= float(params.sigma_hit) <= 1.15 * np.hypot(floor, sigma)
    # max-range readings score log z_max alone, so the likelihood's optimum is their fraction
    assert abs(float(params.z_max) - float(jnp.mean(z >= sensor.max_range))) < 0.01
    assert float(params.z_hit + params.z_rand + params.z_max) == pytest.approx(1.0, abs=1e-5)
    assert float(after) > float(before) + 0.5
    # and the table model MCL uses improves by as much
    table_before = table_log_likelihood(room.grid, wrong, init, z, x)
    table_after = table_log_likelihood(room.grid, sensor, params, z, x)
    assert float(table_after) > float(table_before) + 0.5
    assert float(table_after) == pytest.approx(float(after), abs=0.05)


def test_geometry_gradient_exists_only_in_the_smooth_field(room, scans):
    z, x = scans
    z, x = z[:20], x[:20]
    params = likelihood_field_params()
    distance = boundary_distance(room.grid)

    def smooth(fov):
        sensor = make_sensor(64, fov=fov, max_range=4.0)
        return jnp.mean(smooth_log_likelihood(distance, room.grid, params, sensor, z, x))

    def table(fov):
        return table_log_likelihood(room.grid, make_sensor(64, fov=fov, max_range=4.0), params, z, x)

    fov = jnp.float32(np.deg2rad(100.0))
    assert float(jax.jit(jax.grad(table))(fov)) == 0.0
    # widening towards the true 120 deg raises the likelihood
    assert float(jax.jit(jax.grad(smooth))(fov)) > 0.0


@pytest.mark.parametrize("z_short", [0.3, 0.0])
def test_short_fit_recovers_the_short_readings_of_beam_model_scans(room, scans, z_short):
    """Scans drawn from the beam model at the room's exact poses with short readings of weight
    z_short and rate 2/m (or none). Of 6,400 beams the short fraction has binomial std 0.006;
    random readings before z* (z_rand·z*/max range, at most 0.05) can pass for short ones and
    short ones that land at a wall for hits, hence 0.03, and a rate within 20 %."""
    _, x = scans
    truth = beam_params(z_hit=0.9 - z_short, z_short=z_short, z_max=0.05, z_rand=0.05,
                        sigma_hit=0.03, lambda_short=2.0)
    expected = ray_caster(room.grid).expected_ranges(room.sensor, x)
    z = sample_beam_model(jax.random.key(5), expected, truth, room.sensor.max_range)
    params, short, _, before, after = fit_short_sensor(
        room.grid, z, x, room.sensor, likelihood_field_params(), short_params(0.1, 1.0), steps=300)
    assert abs(float(short.z_short) - z_short) < 0.03
    if z_short > 0:
        assert abs(float(short.lambda_short) - 2.0) < 0.4
    assert float(short.range_bias) == 0.0  # given, not fitted
    assert float(params.z_hit + params.z_rand + params.z_max) == pytest.approx(1.0, abs=1e-5)
    assert float(after) > float(before)


def _synthetic_pairs(key, n):
    """Known true motions and odometry drawn from them by the project's noise model."""
    k_u, k_x, k_noise = jax.random.split(key, 3)
    lo = jnp.array([-0.6, 0.05, -0.6])
    hi = jnp.array([0.6, 0.5, 0.6])
    u_true = jax.random.uniform(k_u, (n, 3), minval=lo, maxval=hi)
    x_old = jax.random.uniform(k_x, (n, 3), minval=-3.0, maxval=3.0)
    u = add_odometry_noise(k_noise, u_true, make_noise(*DEFAULT_ODOMETRY_NOISE))
    return x_old, u, compose(x_old, u_true)


def test_motion_fit_recovers_alpha_from_its_own_noise_model():
    x_old, u, x_new = _synthetic_pairs(jax.random.key(3), 3000)
    fit = fit_motion(x_old, u, x_new, INIT, steps=500)
    wald, se_log = _wald(lambda noise: increment_log_likelihood(x_old, u, x_new, noise),
                         fit.noise.alpha, DEFAULT_ODOMETRY_NOISE)
    # the model is exact here, so the Wald statistic is χ²(4); the test is not vacuous: every α
    # is known to within 10 % (one σ), so a 40 % error in any of them fails
    assert wald < WALD_999
    assert (se_log < 0.1).all()
    np.testing.assert_allclose(fit.stderr / fit.noise.alpha, se_log, rtol=0.02)
    assert float(fit.log_lik_after) > float(fit.log_lik_before)


def test_motion_fit_recovers_the_room_trials_odometry_noise(room):
    s = room.stream
    x_old = jnp.concatenate([s.x0[None], s.x_true[:-1]])
    fit = fit_motion(x_old, s.u, s.x_true, INIT, steps=500)
    # the room's odometry is drawn from the same model (add_odometry_noise of the true increments,
    # rotation-only below 1e-4 m), about a third of the steps turning in place
    wald, se_log = _wald(lambda noise: increment_log_likelihood(x_old, s.u, s.x_true, noise),
                         fit.noise.alpha, DEFAULT_ODOMETRY_NOISE)
    assert wald < WALD_999
    assert (se_log < 0.1).all()


def test_gap_fit_recovers_alpha_from_sparse_known_positions(room):
    s = room.stream
    known = jnp.arange(0, s.u.shape[0], 20)
    fit = fit_motion_segments(s.u, s.x_true, s.x0, known, INIT, steps=500)
    alpha = np.asarray(fit.noise.alpha)
    # 279 gaps of 20 steps: standard errors of 10-25 %, and the drift model is first order in
    # the noise with the variances taken from the noisy odometry (E u² = u_true² + var), so it
    # reads low by up to 30 % at this trial's large noise (α3 = 0.05 is 22 % per step)
    ratio = alpha / np.asarray(DEFAULT_ODOMETRY_NOISE)
    assert ((ratio > 0.6) & (ratio < 1.4)).all(), ratio
    assert float(fit.log_lik_after) > float(fit.log_lik_before)


def test_command_prints_the_fitted_values(room, monkeypatch, capsys):
    monkeypatch.setattr("spcoa_jax.localize.calibrate.make_trial", lambda *a, **k: room)
    parser = argparse.ArgumentParser()
    calibrate.add_arguments(parser)
    args = parser.parse_args(["--world", "room", "--steps", "200", "--scans", "100",
                              "--fov-deg", "100", "--json"])
    assert calibrate.main(args) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("z_hit", "z_rand", "z_max", "sigma_hit", "fov_deg", "angle_offset_deg",
                "alpha1", "alpha2", "alpha3", "alpha4"):
        assert np.isfinite(out[key]), key
    assert abs(out["fov_deg"] - 120.0) < 1.0
    assert out["sensor_log_lik_per_beam_after"] > out["sensor_log_lik_per_beam_before"]
    assert out["table_log_lik_per_beam_after"] > out["table_log_lik_per_beam_before"]
    assert out["motion_log_lik_after"] > out["motion_log_lik_before"]
    assert "z_short" not in out


def test_command_fits_short_readings_on_request(room, monkeypatch, capsys):
    monkeypatch.setattr("spcoa_jax.localize.calibrate.make_trial", lambda *a, **k: room)
    parser = argparse.ArgumentParser()
    calibrate.add_arguments(parser)
    args = parser.parse_args(["--world", "room", "--steps", "100", "--scans", "100", "--short",
                              "--range-bias", "0.05", "--json"])
    assert calibrate.main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert 0.0 < out["z_short"] < 1.0 and out["lambda_short"] > 0.0
    assert out["range_bias"] == pytest.approx(0.05)
    assert out["sensor_log_lik_per_beam_after"] > out["sensor_log_lik_per_beam_before"]
