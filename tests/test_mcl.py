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


@pytest.fixture(scope="module")
def kidnapped(stream):
    """Two laps of the loop; at the start of the second the robot is carried half a lap away
    (the odometry does not see it: its next increment is an ordinary step)."""
    half = stream.u.shape[0] // 2
    roll = lambda a: jnp.roll(a, -half, axis=0)  # noqa: E731
    return stream._replace(u=jnp.concatenate([stream.u, roll(stream.u)]),
                           z=jnp.concatenate([stream.z, roll(stream.z)]),
                           x_true=jnp.concatenate([stream.x_true, roll(stream.x_true)]))


@pytest.mark.parametrize("inject", ["none", "uniform"])
def test_augmented_mcl_recovers_a_kidnapped_robot(world, kidnapped, model, inject):
    config = MCLConfig(inject=inject, alpha_slow=0.01, alpha_fast=0.2,
                       evidence_scale=float(SENSOR.angles.shape[0]))
    _, trace = mcl(jax.random.key(4), particles_at(kidnapped.x0, 2000), kidnapped.u, kidnapped.z,
                   model, NOISE, config, grid=world)
    err = np.asarray(localization_error(trace.mean, kidnapped.x_true))
    lap = kidnapped.u.shape[0] // 2
    assert err[:lap].max() < 0.2  # tracking: w_fast stays above w_slow, nothing injected
    assert float(np.asarray(trace.injected)[:lap].max()) == 0.0
    if inject == "none":
        assert err[-10:].min() > 0.5  # the plain filter stays where the robot was
    else:
        assert float(np.asarray(trace.injected)[lap:].max()) > 0.0
        assert err[-10:].max() < 0.2


def test_injection_rate_follows_table_8_3():
    """w_slow, w_fast are exponential averages of the evidence; the rate is 1 - w_fast/w_slow."""
    from spcoa_jax.localize.mcl import Recovery, injection_rate

    config = MCLConfig(alpha_slow=0.05, alpha_fast=0.5)
    log_ev = np.log(np.array([1.0, 2.0, 2.0, 0.5, 0.01, 0.01, 3.0]))
    slow = fast = 0.0
    recovery = Recovery(jnp.float32(-jnp.inf), jnp.float32(-jnp.inf))
    for value in log_ev:
        slow += config.alpha_slow * (np.exp(value) - slow)
        fast += config.alpha_fast * (np.exp(value) - fast)
        recovery, rate = injection_rate(recovery, jnp.float32(value), config)
        np.testing.assert_allclose(float(rate), max(0.0, 1.0 - fast / slow), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(np.exp(float(recovery.log_slow)), slow, rtol=1e-5)


def test_injection_config_is_checked(world, stream, model):
    with pytest.raises(ValueError, match="needs the grid"):
        mcl(jax.random.key(0), particles_at(stream.x0, 10), stream.u, stream.z, model, NOISE,
            MCLConfig(inject="uniform"))
    with pytest.raises(ValueError, match="must be one of"):
        mcl(jax.random.key(0), particles_at(stream.x0, 10), stream.u, stream.z, model, NOISE,
            MCLConfig(inject="everywhere"), grid=world)


@pytest.mark.slow
def test_sigverse_beam_skip_tracks_past_the_unmapped_furniture(sigverse_path):
    """SIGVerseV2 steps 1000-1399 from the pseudo-truth at step 999 (close to the truth: the
    teachings 941 and 1,042 around it have 7-8 cm corrections), scored at the seven teaching
    steps only, where the truth is exact. The plain likelihood field follows the faces the map
    lacks (0.62-2.3 m off from teaching 1,240 on, seeds 0-3); with the problem's beam skipping
    the filter stays within 0.27 m."""
    from spcoa_jax.localize.problem import data_problem, sensor_model

    problem = data_problem(sigverse_path)
    s, a, b = problem.stream, 1000, 1400
    teach = np.sort(problem.teach_steps[(problem.teach_steps >= a) & (problem.teach_steps < b)])
    assert len(teach) == 7

    def teaching_errors(model):
        _, trace = mcl(jax.random.key(0), particles_at(s.x_true[a - 1], 1000), s.u[a:b], s.z[a:b],
                       model, problem.noise)
        return np.asarray(localization_error(trace.mean, s.x_true[a:b]))[teach - a]

    plain = teaching_errors(likelihood_field(problem.grid, problem.sensor, problem.lf_params))
    skipping = teaching_errors(sensor_model(problem))
    assert plain[3:].min() > 0.5
    assert skipping.max() < 0.4
