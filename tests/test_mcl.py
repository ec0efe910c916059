"""MCL end to end on a small simulated world with a known answer."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.tree_util import Partial

from spcoa_jax.localize.mcl import MCLConfig, mcl, particles_at, particles_uniform
from spcoa_jax.metrics import ear, localization_error
from spcoa_jax.robot.grid import make_grid
from spcoa_jax.robot.motion import make_noise
from spcoa_jax.robot.sensor import (
    DistanceFilter,
    ShortReadings,
    beam_params,
    likelihood_field,
    likelihood_field_params,
    make_sensor,
    range_lookup,
    ray_caster,
    short_params,
)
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
    _, aided = mcl(jax.random.key(2), start, stream.u, blind, model, NOISE,
                   extra=Partial(extra, jnp.float32(0.05)), extra_data=data)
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
@pytest.mark.parametrize("tracking", [False, True])
def test_sigverse_tracks_past_the_unmapped_furniture(sigverse_path, tracking):
    """SIGVerseV2 steps 1000-1399 from the pseudo-truth at step 999 (close to the truth: the
    teachings 941 and 1,042 around it have 7-8 cm corrections), scored at the seven teaching
    steps only, where the truth is exact. The stretch where the map lacks the faces the sensor
    sees (with the first calibration the plain field drifted 0.62-2.3 m off from teaching 1,240
    on); with the problem's sensor model (beam skipping, tempered scans) the filter stays within
    0.4 m, with either setting (global runs' or known-start runs')."""
    from spcoa_jax.localize.problem import data_problem

    problem = data_problem(sigverse_path, tracking=tracking)
    s, a, b = problem.stream, 1000, 1400
    teach = np.sort(problem.teach_steps[(problem.teach_steps >= a) & (problem.teach_steps < b)])
    assert len(teach) == 7
    _, trace = mcl(jax.random.key(0), particles_at(s.x_true[a - 1], 1000), s.u[a:b], s.z[a:b],
                   problem.model, problem.noise)
    errors = np.asarray(localization_error(trace.mean, s.x_true[a:b]))[teach - a]
    assert errors.max() < 0.4


def test_map_prior_drops_poses_off_the_free_cells(world, model):
    """p(x | m): after a step that moves nothing and a scan that says nothing (every beam at
    max range), particles in the pillar, in the wall or off the map carry no weight, and the
    free ones share it equally; with ``off_free_log_p = 0`` the map is ignored."""
    from spcoa_jax.localize.mcl import Particles

    free = [[2.0, 1.5, 0.0], [3.0, 1.0, 1.0], [1.5, 2.6, -2.0]]
    off = [[0.9, 2.0, 0.0],    # in the pillar
           [0.01, 1.5, 0.0],   # in the wall
           [-1.0, 1.0, 0.0], [5.0, 1.0, 0.0], [2.0, 9.0, 0.0]]  # off the map
    x = jnp.asarray(free + off, jnp.float32)
    start = Particles(x, jnp.full(len(x), -np.log(len(x)), jnp.float32))
    u = jnp.zeros((1, 3))
    z = jnp.full((1, SENSOR.angles.shape[0]), SENSOR.max_range)
    still = make_noise(0.0, 0.0, 0.0, 0.0)
    config = MCLConfig(ess_threshold=0.0)  # no resampling: the final weights are the step's
    final, _ = mcl(jax.random.key(0), start, u, z, model, still, config, grid=world)
    w = np.exp(np.asarray(final.log_w))
    np.testing.assert_allclose(w[:3], 1 / 3, rtol=1e-5)
    assert w[3:].max() < 1e-30
    ignored, _ = mcl(jax.random.key(0), start, u, z, model, still,
                     config._replace(off_free_log_p=0.0), grid=world)
    np.testing.assert_allclose(np.exp(np.asarray(ignored.log_w)), 1 / len(x), rtol=1e-5)


def test_a_cloud_wholly_off_the_free_cells_restarts_uniform(world, model):
    """``restart_lost``: a cloud that is all in the wall and off the map has left every pose the
    map allows; it restarts uniform over the free cells (each in the room, spread over it).
    A cloud with one particle on a free cell keeps going; without the option nothing moves."""
    from spcoa_jax.localize.mcl import Particles
    from spcoa_jax.robot.grid import free_mask, world_to_cell

    lost = jnp.asarray(np.tile([[0.01, 1.5, 0.0], [-1.0, 1.0, 0.0], [2.0, 9.0, 0.0]],
                               (200, 1)), jnp.float32)
    start = lambda x: Particles(x, jnp.full(len(x), -np.log(len(x)), jnp.float32))
    u = jnp.zeros((1, 3))
    z = jnp.full((1, SENSOR.angles.shape[0]), SENSOR.max_range)
    still = make_noise(0.0, 0.0, 0.0, 0.0)
    config = MCLConfig(ess_threshold=0.0, restart_lost=True)
    final, trace = mcl(jax.random.key(0), start(lost), u, z, model, still, config, grid=world)
    x = np.asarray(final.x)
    rc = np.asarray(world_to_cell(world, jnp.asarray(x[:, :2])))
    assert np.asarray(free_mask(world))[rc[:, 0], rc[:, 1]].all()
    # uniform over the free area: the x-coordinates' mean and spread are the room's (4 m wide,
    # walls and the two blocks aside), within 5 standard errors of 600 draws
    assert abs(x[:, 0].mean() - 2.0) < 5 * 1.1 / np.sqrt(len(x)) + 0.05
    assert 0.9 < x[:, 0].std() < 1.25
    assert float(trace.injected[0]) == 1.0
    kept = lost.at[0].set(jnp.asarray([2.0, 1.5, 0.0]))
    final, trace = mcl(jax.random.key(0), start(kept), u, z, model, still, config, grid=world)
    np.testing.assert_allclose(np.asarray(final.x), np.asarray(kept), atol=1e-3)
    assert float(trace.injected[0]) == 0.0
    final, _ = mcl(jax.random.key(0), start(lost), u, z, model, still,
                   config._replace(restart_lost=False), grid=world)
    np.testing.assert_allclose(np.asarray(final.x), np.asarray(lost), atol=1e-3)


def _named_places(stream, steps):
    """Θ of one concept per step in ``steps``, a tight Gaussian (σ = 0.1 m) at the robot's true
    position there, each with its own word; and the utterances naming them at those steps."""
    from spcoa_jax.concepts.hyper import Theta
    from spcoa_jax.localize.concept_mcl import Utterances

    n, T = len(steps), stream.u.shape[0]
    W = np.full((n, n), 0.05 / (n - 1)) + np.eye(n) * (0.95 - 0.05 / (n - 1))
    theta = Theta(log_W=jnp.log(jnp.asarray(W, jnp.float32)),
                  mu=stream.x_true[jnp.array(steps), :2],
                  Sigma=jnp.broadcast_to(0.01 * jnp.eye(2), (n, 2, 2)),
                  log_phi=jnp.log(jnp.asarray(np.eye(n) + 1e-30, jnp.float32)),
                  log_pi=jnp.full(n, -np.log(n), jnp.float32))
    heard = np.zeros(T, bool)
    O = np.zeros((T, n), np.float32)
    for c, t in enumerate(steps):
        heard[t], O[t, c] = True, 1.0
    return theta, Utterances(jnp.asarray(heard), jnp.asarray(O))


def test_concept_proposal_revives_a_captured_cloud_only_where_the_belief_allows_it(world, stream, model):
    """Known answer: global MCL with 200 particles in the two-pillar room settles within a few
    scans on whichever pose its few particles explain best, in most trials the near-mirror
    image of the truth, long before the names are heard at steps 5 and 25. Reweighting by the
    name (Algorithm 2) cannot bring back particles that are gone, and neither can the proposal
    with importance weights against the cloud alone: its draws at the named place lie where
    the predicted belief has no mass, so it estimates that belief's posterior, the captured
    mode (the old 1/M weight brought every trial back, from a filter that no longer estimated
    a posterior). A predicted belief that keeps δ = 0.05 for "the robot is anywhere" (the
    default, :func:`~spcoa_jax.localize.concept_mcl.proposal_params`) is a belief under which
    the named place is possible, and the proposal then brings the captured trials back. Where
    the cloud was not captured, the proposal keeps it on the truth."""
    from spcoa_jax.localize.concept_mcl import (
        concept_log_likelihood,
        concept_proposal,
        proposal_params,
        speech_evidence,
    )

    theta, spoken = _named_places(stream, [5, 25])
    silent = spoken._replace(heard=jnp.zeros_like(spoken.heard))  # plain MCL, one compiled scan

    @jax.jit
    def final_errors(spoken, fraction, lost):
        def run(key):
            k_init, k_run = jax.random.split(key)
            start = particles_uniform(k_init, world, 200)
            params = proposal_params(theta, fraction, world, lost)
            _, trace = mcl(k_run, start, stream.u, stream.z, model, NOISE, grid=world,
                           extra=Partial(concept_log_likelihood, speech_evidence(theta)),
                           extra_data=spoken, propose_data=spoken,
                           propose=Partial(concept_proposal, params))
            return localization_error(trace.mean, stream.x_true)[-20:].max()
        return jax.vmap(run)(jax.random.split(jax.random.key(7), 16))

    plain, reweighted, proposed, defended = (
        np.asarray(final_errors(s, jnp.float32(f), jnp.float32(d)))
        for s, f, d in ((silent, 0.0, 0.0), (spoken, 0.0, 0.0), (spoken, 0.5, 0.0),
                        (spoken, 0.5, 0.05)))
    assert (plain > 0.3).sum() >= 10 and (reweighted > 0.3).sum() >= 10
    assert (proposed > 0.3).sum() >= 10 and proposed[reweighted < 0.2].max() < 0.2
    # a belief that allows δ = 0.05 for a lost robot: the draws at the named place now carry
    # weight and the scans confirm them (13 captured of 16 without the proposal, 0 here)
    assert (defended > 0.3).sum() <= 2 and defended[reweighted < 0.2].max() < 0.2


def test_misheard_name_does_not_capture_the_cloud_a_correct_one_helps(world, stream, model):
    """Known answer: the cloud starts half at the true pose and half at its mirror image through
    the room's centre, which the off-centre pillars tell apart by ~0.6 nats a step (scans
    tempered to 1/10), so plain MCL ends on the truth. At step 3 the robot hears the mirror
    place's word from a confident Θ (W = 1 − 1e-5): eq. 23 with ε = 0, joint or conditional,
    takes 11.5 nats from the true half, no particle survives there, and every trial ends 2.3 m
    off. With ε = 0.1 the name takes at most log(1 + 9 · 2) ≈ 2.9 nats, the true half keeps
    particles, and the scans bring every trial back. The correct word with ε = 0.1 still
    settles the cloud at once (≤ 0.05 m at the name, where plain MCL is still between the two)."""
    from spcoa_jax.concepts.hyper import Theta
    from spcoa_jax.localize.concept_mcl import Utterances, concept_log_likelihood, speech_evidence
    from spcoa_jax.localize.mcl import Particles
    from spcoa_jax.robot.motion import wrap_angle
    from spcoa_jax.robot.sensor import Tempered

    T, s, M = stream.u.shape[0], 3, 400
    centre = jnp.array([2.0, 1.5])
    mirror = lambda x: jnp.concatenate([2 * centre - x[..., :2], wrap_angle(x[..., 2:] + jnp.pi)], -1)
    x0 = jnp.asarray(stream.x0)
    start = Particles(jnp.concatenate([jnp.tile(x0, (M // 2, 1)), jnp.tile(mirror(x0), (M // 2, 1))]),
                      jnp.full(M, -np.log(M), jnp.float32))
    here = stream.x_true[s, :2]
    W = np.array([[1 - 1e-5, 1e-5], [1e-5, 1 - 1e-5]], np.float32)
    theta = Theta(jnp.log(jnp.asarray(W)), jnp.stack([here, 2 * centre - here]),
                  jnp.broadcast_to(0.01 * jnp.eye(2), (2, 2, 2)),
                  jnp.log(jnp.asarray(np.eye(2) + 1e-30, jnp.float32)), jnp.full(2, -np.log(2.0)))
    tempered = Tempered(model, jnp.float32(0.1))

    @jax.jit
    def errors(word, heard, epsilon, conditional):
        O = jnp.zeros((T, 2)).at[s, word].set(1.0)
        spoken = Utterances(jnp.zeros(T, bool).at[s].set(heard), O)

        def run(key):
            _, trace = mcl(key, start, stream.u, stream.z, tempered, NOISE, grid=world,
                           extra_data=spoken,
                           extra=Partial(concept_log_likelihood,
                                         speech_evidence(theta, epsilon, conditional)))
            e = localization_error(trace.mean, stream.x_true)
            return e[s], e[-20:].max()
        return jax.vmap(run)(jax.random.split(jax.random.key(3), 8))

    plain_at, plain_end = (np.asarray(a) for a in errors(0, False, 0.0, True))
    assert plain_end.max() < 0.1 and plain_at.min() > 0.1
    for conditional in (False, True):
        _, captured = errors(1, True, 0.0, conditional)
        assert np.asarray(captured).min() > 2.0
    _, robust = errors(1, True, 0.1, True)
    assert np.asarray(robust).max() < 0.1
    helped, end = (np.asarray(a) for a in errors(0, True, 0.1, True))
    assert helped.max() < 0.05 and end.max() < 0.1


def test_concept_proposal_replaces_particles_only_where_the_cloud_disagrees(stream, model):
    """The hook's draws: nothing at silent steps; at an utterance, poses at p(x | O_t, Θ) with
    headings uniform (Kolmogorov-Smirnov), to replace the whole fraction of a cloud that is
    elsewhere and almost none of one already at the named place. A filter that tracks the
    robot is left alone: its steps match those of the filter without the hook, as draws."""
    from scipy import stats

    from spcoa_jax.localize.concept_mcl import ConceptProposal, concept_proposal

    theta, spoken = _named_places(stream, [5, 25])
    params = ConceptProposal(theta, jnp.float32(0.3))
    M = 4000
    uniform_w = jnp.full(M, -np.log(M), jnp.float32)
    elsewhere = jnp.zeros((M, 3))
    there = jnp.zeros((M, 3)).at[:, :2].set(theta.mu[1])
    silent = jax.tree.map(lambda a: a[0], spoken)
    heard = jax.tree.map(lambda a: a[25], spoken)
    propose = jax.jit(concept_proposal)
    assert float(propose(params, silent, jax.random.key(0), elsewhere, uniform_w).rate) == 0.0
    fresh, _, rate = propose(params, heard, jax.random.key(1), elsewhere, uniform_w)
    assert float(rate) == pytest.approx(0.3, abs=1e-6)
    assert float(propose(params, heard, jax.random.key(1), there, uniform_w).rate) < 0.01
    fresh = np.asarray(fresh)
    assert stats.kstest((fresh[:, 2] + np.pi) / (2 * np.pi), "uniform").pvalue > 1e-3
    # W's 0.95 vs 0.05 for the heard word puts 95 % of the draws at its place
    near = np.linalg.norm(fresh[:, :2] - np.asarray(theta.mu[1]), axis=1) < 0.5
    assert abs(near.mean() - 0.95) < 4 * np.sqrt(0.95 * 0.05 / M)
    start = particles_at(stream.x0, 1000)
    _, plain = mcl(jax.random.key(2), start, stream.u, stream.z, model, NOISE)
    _, hooked = mcl(jax.random.key(2), start, stream.u, stream.z, model, NOISE,
                    propose=Partial(concept_proposal, params), propose_data=spoken)
    injected = np.asarray(hooked.injected)
    assert injected.max() < 0.02 and injected[np.asarray(~spoken.heard)].max() == 0.0
    np.testing.assert_array_equal(np.asarray(hooked.mean[:5]), np.asarray(plain.mean[:5]))
    err = np.asarray(localization_error(hooked.mean, stream.x_true))
    assert err.max() < 0.1


def test_a_shared_gate_gives_each_run_its_own_speech_terms(stream):
    """Runs vmapped with schedules of their own: with the union as the shared ``gate`` the
    hooks stay a branch, and each run still gets its own term (the name where it hears one,
    nothing where it does not), as the batched ``heard`` alone gives it."""
    from spcoa_jax.localize.concept_mcl import (
        ConceptProposal,
        Utterances,
        concept_log_likelihood,
        concept_proposal,
        speech_evidence,
    )

    theta, _ = _named_places(stream, [10, 40])
    s = jnp.linspace(0.0, 1.0, 6)[:, None]  # from the first place to the second
    x = (1 - s) * stream.x_true[None, 10] + s * stream.x_true[None, 40]
    O = jnp.asarray([[1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    heard = jnp.asarray([True, False, True])
    params = speech_evidence(theta)

    def both(heard_r, O_r, gate):
        data = Utterances(heard_r, O_r, gate)
        fresh, _, rate = concept_proposal(ConceptProposal(theta, jnp.float32(0.5)), data,
                                          jax.random.key(3), x, jnp.full(6, -np.log(6.0)))
        return concept_log_likelihood(params, data, x), fresh, rate

    gated = jax.vmap(both, in_axes=(0, 0, None))(heard, O, jnp.bool_(True))
    selected = jax.vmap(lambda h, o: both(h, o, None))(heard, O)
    for a, b in zip(gated, selected):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-6)
    loglik, fresh, rate = (np.asarray(a) for a in gated)
    assert np.all(loglik[1] == 0.0) and rate[1] == 0.0
    np.testing.assert_array_equal(fresh[1], np.asarray(x))
    assert np.ptp(loglik[0]) > 0.1 and rate[0] > 0.0
    silent = jax.vmap(both, in_axes=(0, 0, None))(jnp.zeros(3, bool), O, jnp.bool_(False))
    assert np.all(np.asarray(silent[0]) == 0.0) and np.all(np.asarray(silent[2]) == 0.0)


def test_distance_filter_keeps_the_cloud_off_an_unmapped_box():
    """A 4 m × 2 m corridor; for steps 5-44 a box the map lacks stands 0.3 m in front of the end
    wall, across the middle beams. The likelihood field pulls the cloud forward, to where the box
    readings would land on the mapped wall (0.3 m); the distance filter drops those beams (their
    P(short) is high under the belief) and tracks on the side walls and the odometry."""
    occ = np.zeros((40, 80), np.float32)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = 1.0
    mapped = make_grid(occ, 0.05)
    boxed = occ.copy()
    boxed[8:32, 73:79] = 1.0
    sensor = make_sensor(beams=16, fov=np.deg2rad(60), max_range=4.0)
    steps = 50
    x = np.linspace(0.4, 1.9, steps + 1)
    poses = np.column_stack([x, np.full_like(x, 1.0), np.zeros_like(x)]).astype(np.float32)
    noise = make_noise(0.01, 0.005, 0.01, 0.005)
    scans = beam_params(z_hit=0.9, z_short=0.02, z_max=0.04, z_rand=0.04, sigma_hit=0.02)
    clear = simulate_stream(jax.random.key(1), ray_caster(mapped), sensor, poses[0], poses[1:], noise, scans)
    blocked = simulate_stream(jax.random.key(1), ray_caster(make_grid(boxed, 0.05)), sensor, poses[0],
                              poses[1:], noise, scans)
    box_on = (np.arange(steps) >= 5) & (np.arange(steps) < 45)
    z = jnp.where(box_on[:, None], blocked.z, clear.z)
    field = likelihood_field(mapped, sensor, likelihood_field_params(0.8, 0.1, 0.1, 0.1))
    short = ShortReadings(field, range_lookup(mapped, sensor, headings=180), short_params(0.2, 0.1))
    # a generous motion model, so that a pull has room to act
    run = lambda model: localization_error(mcl(
        jax.random.key(0), particles_at(clear.x0, 300), clear.u, z, model,
        make_noise(0.05, 0.01, 0.2, 0.01), MCLConfig(ess_threshold=1.0), grid=mapped)[1].mean,
        clear.x_true)
    plain = np.asarray(run(field))
    filtered = np.asarray(run(DistanceFilter(short, jnp.float32(0.5))))
    assert plain[box_on].mean() > 0.15 and plain.max() > 0.25
    assert filtered[box_on].mean() < 0.04 and filtered.max() < 0.1
