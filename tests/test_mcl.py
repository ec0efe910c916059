"""MCL end to end on a small simulated world with a known answer."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spcoa_jax.localize.mcl import MCLConfig, mcl, particles_at, particles_uniform
from spcoa_jax.localize.motion import make_noise
from spcoa_jax.localize.sensor import beam_params, likelihood_field, likelihood_field_params, make_sensor, ray_caster
from spcoa_jax.metrics import ear, localization_error
from spcoa_jax.world.grid import make_grid
from spcoa_jax.world.simulate import simulate_stream

NOISE = make_noise(0.02, 0.005, 0.02, 0.005)
SENSOR = make_sensor(beams=24, fov=np.deg2rad(240), max_range=5.0)


@pytest.fixture(scope="module")
def world():
    """A 4 m × 3 m room with an off-centre pillar (so global localization is unambiguous)."""
    occ = np.zeros((60, 80), np.float32)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = 1.0
    occ[35:45, 15:22] = 1.0
    occ[10:14, 55:70] = 1.0
    return make_grid(occ, 0.05)


def _loop(steps=80):
    """A rounded-rectangle path around the room's middle."""
    s = np.linspace(0, 2 * np.pi, steps, endpoint=False)
    x = np.column_stack([2.0 + 1.2 * np.cos(s), 1.5 + 0.8 * np.sin(s)])
    d = np.gradient(x, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0])
    return np.column_stack([x, yaw]).astype(np.float32)


@pytest.fixture(scope="module")
def stream(world):
    poses = _loop()
    return simulate_stream(jax.random.key(1), ray_caster(world), SENSOR, poses[0], poses[1:],
                           NOISE, beam_params(sigma_hit=0.03))


@pytest.fixture(scope="module")
def model(world):
    return likelihood_field(world, SENSOR, likelihood_field_params(sigma_hit=0.1))


def test_tracking_from_known_start(stream, model):
    _, trace = mcl(jax.random.key(0), particles_at(stream.x0, 500), stream.u, stream.z, model, NOISE,
                   MCLConfig(lag=10))
    err = localization_error(trace.mean, stream.x_true)
    assert float(err.mean()) < 0.08
    assert float(ear(err)) == 1.0
    smoothed = localization_error(trace.smoothed, stream.x_true)
    assert float(smoothed.mean()) < float(err.mean())
    assert np.all(np.isfinite(np.asarray(trace.log_evidence)))


def test_global_localization_converges(world, stream, model):
    start = particles_uniform(jax.random.key(5), world, 4000)
    _, trace = mcl(jax.random.key(2), start, stream.u, stream.z, model, NOISE)
    err = np.asarray(localization_error(trace.mean, stream.x_true))
    assert float(trace.ess[0]) < 0.1 * 4000  # the first scan rules out most of the room
    assert err[-20:].max() < 0.2


def test_same_key_same_numbers_and_vmap_over_trials(stream, model):
    run = lambda key: mcl(key, particles_at(stream.x0, 500), stream.u, stream.z, model, NOISE)[1].mean
    a, b = run(jax.random.key(3)), run(jax.random.key(3))
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    keys = jax.random.split(jax.random.key(3), 3)
    batched = jax.vmap(run)(keys)
    np.testing.assert_allclose(np.asarray(batched[1]), np.asarray(run(keys[1])), atol=1e-5)


def test_extra_loglik_hook_pulls_particles(world, stream, model):
    """With a blind sensor, an extra term that knows the true position at one step localizes."""
    steps = stream.u.shape[0]
    blind = jnp.full_like(stream.z, SENSOR.max_range)
    heard = jnp.zeros(steps, bool).at[5].set(True)
    data = (heard, stream.x_true[:, :2])

    def extra(sigma, d, x):
        heard_t, where = d
        return jnp.where(heard_t, -0.5 * jnp.sum((x[:, :2] - where) ** 2, -1) / sigma ** 2, 0.0)

    start = particles_uniform(jax.random.key(5), world, 2000)
    _, plain = mcl(jax.random.key(2), start, stream.u, blind, model, NOISE)
    _, aided = mcl(jax.random.key(2), start, stream.u, blind, model, NOISE, extra=extra, extra_params=jnp.float32(0.05), extra_data=data)
    e_plain = np.asarray(localization_error(plain.mean, stream.x_true))
    e_aided = np.asarray(localization_error(aided.mean, stream.x_true))
    assert e_aided[5] < 0.1 and e_plain[5] > 0.3
    np.testing.assert_array_equal(e_aided[:5], e_plain[:5])  # before the utterance: identical


@pytest.mark.parametrize("resampler", ["systematic", "stratified", "multinomial", "residual"])
def test_every_resampler_tracks(stream, model, resampler):
    _, trace = mcl(jax.random.key(0), particles_at(stream.x0, 500), stream.u, stream.z, model, NOISE,
                   MCLConfig(resampler=resampler, ess_threshold=1.0))
    assert bool(trace.resampled.all())
    assert float(localization_error(trace.mean, stream.x_true).mean()) < 0.1
