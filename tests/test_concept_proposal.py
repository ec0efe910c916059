"""The concept proposal as an importance sampler (Mixture-MCL): fresh particles weighted by the
predicted belief's density over the proposal's, mixed with the kept ones, estimate the
posterior; the old 1/M weight does not."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spcoa_jax.concepts.hyper import Theta
from spcoa_jax.concepts.likelihood import log_p_x_given_O, sample_x_given_O
from spcoa_jax.localize.concept_mcl import ConceptProposal, Utterances, concept_proposal
from spcoa_jax.localize.mcl import mixture_log_weights, predicted_log_density

# a discrete problem: predicted belief p, proposal q (mass where p has little), likelihood L
P = np.array([0.30, 0.25, 0.20, 0.12, 0.08, 0.05])
Q = np.array([0.05, 0.05, 0.10, 0.20, 0.25, 0.35])
L = np.array([0.10, 0.30, 1.00, 0.60, 0.20, 0.90])
M, REPS = 2000, 400


def _discrete_histograms(old_scheme: bool):
    """[REPS, 6] weighted histograms of the filter's step: M particles from P (equal weights), a
    random fraction (uniform in [0.05, 0.95] per replication) replaced by draws from Q, weighted
    (p/q exact in a discrete space, or the old average weight 1/M), then times L."""
    log_p, log_q, log_l = (jnp.log(jnp.asarray(a, jnp.float32)) for a in (P, Q, L))

    def one(key):
        k_rate, k_take, k_p, k_q = jax.random.split(key, 4)
        rate = jax.random.uniform(k_rate, (), minval=0.05, maxval=0.95)
        take = jax.random.uniform(k_take, (M,)) < rate
        kept = jax.random.categorical(k_p, log_p, shape=(M,))
        fresh = jax.random.categorical(k_q, log_q, shape=(M,))
        s = jnp.where(take, fresh, kept)
        log_w = jnp.full(M, -jnp.log(jnp.float32(M)))
        if old_scheme:
            log_w = jnp.where(take, -jnp.log(jnp.float32(M)), log_w)
        else:
            log_w = mixture_log_weights(log_w, take, log_p[fresh] - log_q[fresh])
        log_w = log_w + log_l[s]
        w = jnp.exp(log_w - jax.scipy.special.logsumexp(log_w))
        return jax.ops.segment_sum(w, s, num_segments=len(P))

    return np.asarray(jax.jit(jax.vmap(one))(jax.random.split(jax.random.key(0), REPS)))


def test_mixture_weights_estimate_the_exact_posterior_of_a_discrete_problem():
    """Known answer: the posterior ∝ L·p. Over 400 independent replications of 2,000
    particles, the mean weighted histogram of the mixture weights is within 4.5 standard errors
    of it in every state (a two-sided 4.5σ miss has probability 7e-6 per state; keys are fixed);
    the standard errors are below 0.002 (the posterior's smallest state is 0.037), so the bound
    says something, and the old scheme's 1/M weight for the fresh particles misses it by more
    than 20 of its standard errors (by 0.1-0.23 in four states)."""
    exact = L * P / np.sum(L * P)
    for old_scheme, expect_close in ((False, True), (True, False)):
        hist = _discrete_histograms(old_scheme)
        se = hist.std(axis=0, ddof=1) / np.sqrt(REPS)
        z = np.abs(hist.mean(axis=0) - exact) / se
        if expect_close:
            assert se.max() < 0.002 and z.max() < 4.5, (se, z)
        else:
            assert z.max() > 20.0, z


def test_mixture_weights_at_the_edges():
    """Nothing replaced: the weights come back as they were, bit for bit (a silent step is the
    filter without the hook). Everything replaced: the fresh weights self-normalized. A side
    whose weights are all zero gives its share to the other, with no NaN."""
    log_w = jnp.log(jnp.asarray([0.1, 0.2, 0.3, 0.4]))
    fresh = jnp.asarray([0.0, 1.0, 2.0, 3.0])
    none, every = jnp.zeros(4, bool), jnp.ones(4, bool)
    np.testing.assert_array_equal(np.asarray(mixture_log_weights(log_w, none, fresh)),
                                  np.asarray(log_w))
    np.testing.assert_allclose(np.asarray(mixture_log_weights(log_w, every, fresh)),
                               np.asarray(fresh - jax.scipy.special.logsumexp(fresh)), rtol=1e-6)
    half = jnp.asarray([True, False, True, False])
    mixed = np.exp(np.asarray(mixture_log_weights(log_w, half, fresh)))
    e2 = np.e ** 2
    np.testing.assert_allclose(mixed, [0.5 / (1 + e2), 0.5 / 3, 0.5 * e2 / (1 + e2), 0.5 * 2 / 3],
                               rtol=1e-5)
    dead = mixture_log_weights(log_w, half, jnp.full(4, -jnp.inf))
    np.testing.assert_allclose(np.exp(np.asarray(dead)), [0.0, 1 / 3, 0.0, 2 / 3], rtol=1e-6)


def test_predicted_density_is_a_density_on_the_pose_space():
    """The kernel density of a small cloud integrates to 1 over (x, y, heading) (a grid sum);
    a cloud collapsed onto one pose keeps the floor's bandwidth: a finite peak of
    N(0 | 0, 0.05² I) · vM(0 | κ = 1 / 0.05²)."""
    key_xy, key_yaw, key_w = jax.random.split(jax.random.key(1), 3)
    x = jnp.concatenate([0.3 * jax.random.normal(key_xy, (40, 2)),
                         jax.random.uniform(key_yaw, (40, 1), minval=-np.pi, maxval=np.pi)], 1)
    log_w = jax.nn.log_softmax(jax.random.normal(key_w, (40,)))
    g = np.linspace(-2.5, 2.5, 101)
    yaw = np.linspace(-np.pi, np.pi, 48, endpoint=False)
    at = np.stack(np.meshgrid(g, g, yaw, indexing="ij"), -1).reshape(-1, 3)
    log_density = jax.jit(predicted_log_density)(x, log_w, jnp.asarray(at, jnp.float32))
    density = np.exp(np.asarray(log_density))
    total = density.sum() * (g[1] - g[0]) ** 2 * (2 * np.pi / len(yaw))
    assert total == pytest.approx(1.0, abs=0.01)
    one = jnp.zeros((10, 3))
    peak = float(jnp.exp(predicted_log_density(one, jnp.full(10, -np.log(10.0)),
                                               jnp.zeros((1, 3)))[0]))
    kappa = 1 / 0.05 ** 2
    from scipy.special import i0e
    expected = 1 / (2 * np.pi * 0.05 ** 2) / (2 * np.pi * i0e(kappa))
    assert peak == pytest.approx(expected, rel=1e-4)


def _one_place(mu, sigma):
    """Θ of one concept with one word and one Gaussian N(mu, sigma² I)."""
    return Theta(log_W=jnp.zeros((1, 1)), mu=jnp.asarray([mu], jnp.float32),
                 Sigma=jnp.asarray([sigma ** 2 * np.eye(2)], jnp.float32),
                 log_phi=jnp.zeros((1, 1)), log_pi=jnp.zeros(1))


def test_proposal_density_is_that_of_its_draws():
    """E_q[f / q] = 1 for a density f: the mean over 20,000 draws of sample_x_given_O of
    N(x | 0, I) / p(x | O_t, Θ) is 1 within 4 standard errors (two places, unequal weights)."""
    theta = Theta(log_W=jnp.log(jnp.asarray([[0.9, 0.1], [0.3, 0.7]])),
                  mu=jnp.asarray([[0.5, 0.0], [-0.5, 0.8]]),
                  Sigma=jnp.asarray([1.2 * np.eye(2), [[1.5, 0.3], [0.3, 1.1]]], jnp.float32),
                  log_phi=jnp.log(jnp.asarray([[1.0, 1e-30], [1e-30, 1.0]])),
                  log_pi=jnp.log(jnp.asarray([0.4, 0.6])))
    O = jnp.asarray([1.0, 0.0])
    xy = sample_x_given_O(jax.random.key(2), theta, O, 20000)
    log_f = -0.5 * jnp.sum(xy * xy, axis=1) - jnp.log(2 * jnp.pi)
    ratio = np.exp(np.asarray(log_f - log_p_x_given_O(theta, O, xy)))
    assert abs(ratio.mean() - 1.0) < 4 * ratio.std() / np.sqrt(len(ratio))


def test_kde_weights_keep_the_posterior_mean_of_a_gaussian_step():
    """Known answer: bel⁻ = N(0, I) in position (heading N(0, 0.3²)), the place name's
    p(x | O_t, Θ) = N((1, 0.5), 1.5² I) (wider than bel⁻, so p/q is bounded), a position
    likelihood N((0.5, 0) | x, I): the posterior mean is (0.25, 0). Half of 1,000 particles are
    redrawn by ``concept_proposal``, mixed and weighted; the fresh half estimates the kernel
    density's bel⁻, N(0, (1 + h²) I) with Silverman's h² = 1250^(-2/7) + 0.05² = 0.133, so the
    estimator's own answer is the posterior of the mixture of the two, 0.258 (0.008 from the
    exact one). Over 64 replications the weighted mean is within 4 standard errors of it, and
    the heading's circular mean of 0; the old 1/M weight ends near 0.40."""
    theta = _one_place((1.0, 0.5), 1.5)
    data = Utterances(jnp.bool_(True), jnp.ones(1))
    params = ConceptProposal(theta, jnp.float32(1.0))
    n, target = 1000, np.array([0.5, 0.0])

    def one(key):
        k_xy, k_yaw, k_prop, k_take = jax.random.split(key, 4)
        x = jnp.concatenate([jax.random.normal(k_xy, (n, 2)),
                             0.3 * jax.random.normal(k_yaw, (n, 1))], 1)
        log_w = jnp.full(n, -jnp.log(jnp.float32(n)))
        proposal = concept_proposal(params, data, k_prop, x, log_w)
        take = jax.random.uniform(k_take, (n,)) < 0.5
        x = jnp.where(take[:, None], proposal.x, x)
        log_lik = -0.5 * jnp.sum((x[:, :2] - target) ** 2, axis=1)

        def mean(log_w):
            w = jax.nn.softmax(log_w + log_lik)
            yaw = jnp.arctan2(w @ jnp.sin(x[:, 2]), w @ jnp.cos(x[:, 2]))
            return jnp.concatenate([w @ x[:, :2], yaw[None]])

        return mean(mixture_log_weights(log_w, take, proposal.log_w)), mean(log_w)

    keys = jax.random.split(jax.random.key(4), 64)
    new, old = (np.asarray(a) for a in jax.lax.map(jax.jit(one), keys))
    h2 = 1250.0 ** (-2 / 7) + 0.05 ** 2
    # the posterior under prior N(0, v I) and likelihood N(target | x, I): evidence and mean
    evidence = lambda v: np.exp(-0.5 * target @ target / (v + 1)) / (v + 1)
    mean_x = lambda v: target[0] * v / (v + 1)
    priors = (1.0, 1.0 + h2)  # the kept half's bel⁻ and the fresh half's kernel density
    expected = sum(evidence(v) * mean_x(v) for v in priors) / sum(evidence(v) for v in priors)
    se = new.std(axis=0, ddof=1) / np.sqrt(len(new))
    assert abs(expected - 0.258) < 1e-3
    assert np.all(np.abs(new.mean(axis=0) - [expected, 0.0, 0.0]) < 4 * se), (new.mean(0), se)
    assert se[0] < 0.01 and old.mean(axis=0)[0] > expected + 0.1, old.mean(0)
