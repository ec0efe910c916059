"""The background-switch word model and the hyper-priors against exact answers: chains of the
tiny problem against the enumerated posterior of (C, i) (switches and hyper-parameters summed
out), the switch model's evidence against a direct product of predictives, the grid evidence
against its dense definition."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import gammaln

from enumeration import assert_chains_match, partition_posterior
from spcoa_jax.concepts.diagnostics import split_rhat
from spcoa_jax.concepts.fit import fit
from spcoa_jax.concepts.hyper import Hyper, counts, factor_terms, log_joint_collapsed
from spcoa_jax.concepts.hyperprior import (FIXED, HyperPrior, log_dirichlet_multinomial_grid,
                                           log_joint_marginal)
from spcoa_jax.concepts.likelihood import log_likelihood, token_log_W
from spcoa_jax.concepts.switch import log_switch_evidence
from spcoa_jax.errors import SpcoaError

TINY = Hyper(L=2, K=2, alpha=1.0, gamma=1.0, beta0=1.0, m0=(0.0, 0.0), kappa0=1.0,
             V0=((0.5, 0.0), (0.0, 0.5)), nu0=3.0, beta_bg=0.7, lambda_a=1.5, lambda_b=1.0)
X = jnp.array([[0.0, 0.1], [0.2, -0.1], [1.2, 1.0], [0.9, 1.3]])
O = jnp.array([[1.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 1.0, 1.0]])
PRIOR = HyperPrior(beta0=(0.2, 1.0, 3.0), V0=(0.1, 0.5, 2.0))
CHAINS, SWEEPS = 3000, 25


def _switch_tables():
    """Every concept-token table s ≤ O of the tiny corpus, [S, N, V]."""
    entries = [(t, v) for t in range(O.shape[0]) for v in range(O.shape[1]) if O[t, v] > 0]
    tables = []
    for split in itertools.product(*[range(int(O[t, v]) + 1) for t, v in entries]):
        s = np.zeros(O.shape, np.float32)
        for (t, v), o in zip(entries, split):
            s[t, v] = o
        tables.append(s)
    return jnp.asarray(np.stack(tables))


def _joint_grid(prior):
    """[C, i, s] the chains' score, log p(x, O, C, i, s) with Θ and the grids summed out, at
    every assignment of the tiny problem (``states`` lists the C and i vectors)."""
    states = jnp.array(list(itertools.product(range(2), repeat=X.shape[0])))
    tables = _switch_tables()

    def lj(C, i, s):
        return (log_joint_marginal(X, s, C, i, TINY, prior, None, 8)
                + log_switch_evidence(O, s, TINY, jnp.ones(O.shape[1], bool)))

    grid = jax.jit(jax.vmap(jax.vmap(jax.vmap(lj, (None, None, 0)), (None, 0, None)),
                            (0, None, None)))(states, states, tables)
    return np.asarray(grid, np.float64), states


def _exact(prior):
    """p(C, i | x, O) by enumeration of C, i and the switches, canonical labels."""
    grid, states = _joint_grid(prior)
    return partition_posterior(np.logaddexp.reduce(grid, axis=-1), states)


@pytest.fixture(scope="module")
def switch_fit():
    """The switch model with hyper-priors on β0 and V0, traced: one compile for the tests below
    (the sweep is the switch sampler's and the hyper-priors' steps together)."""
    return fit(jax.random.key(11), X, O, TINY, chains=CHAINS, iterations=SWEEPS, words="switch",
               sampler="collapsed", prior=PRIOR, trace=True)


@pytest.mark.slow
def test_switch_chains_match_enumerated_posterior(switch_fit):
    # switches, β0 and V0 summed out of the enumeration
    assert_chains_match(switch_fit.state.C, switch_fit.state.i, _exact(PRIOR))


def test_trace_ends_at_the_score_and_settles_at_its_posterior_mean(switch_fit):
    trace = switch_fit.trace
    assert trace.log_joint.shape == trace.concepts.shape == (CHAINS, SWEEPS)
    # the last sweep's entry is the state the chain is scored and reported by
    np.testing.assert_allclose(trace.log_joint[:, -1], switch_fit.log_joint, rtol=1e-6)
    used = (np.asarray(switch_fit.state.C)[:, :, None] == np.arange(TINY.L)).any(1).sum(1)
    np.testing.assert_array_equal(trace.concepts[:, -1], used)
    # in the second half the chains sample the posterior (the test above), so each entry is the
    # score of a posterior draw: the mean over chains matches the enumerated expectation within
    # 4 standard errors of the chains' (independent) late means
    grid, _ = _joint_grid(PRIOR)
    expected = np.sum(np.exp(grid - np.logaddexp.reduce(grid, axis=None)) * grid)
    late = np.asarray(trace.log_joint, np.float64)[:, SWEEPS // 2:]
    means = late.mean(axis=1)
    assert abs(means.mean() - expected) < 4 * means.std(ddof=1) / np.sqrt(CHAINS)
    # and the chains, spread from random starts in the first sweeps, agree later: split-R̂ falls
    early = np.asarray(trace.log_joint)[:, :4]
    assert split_rhat(early, rank=True) > split_rhat(late, rank=True) > 1.0


def test_switch_evidence_is_the_product_of_sequential_predictives():
    # p(background words, switches) token by token: Beta–Bernoulli and Pólya urn predictives
    s = np.array([[1, 0, 0], [0, 0, 0], [0, 1, 0], [0, 0, 1]], np.float64)
    Onp = np.asarray(O, np.float64)
    V, h = Onp.shape[1], TINY
    log_p, S1, S0, m = 0.0, 0, 0, np.zeros(V)
    for t in range(Onp.shape[0]):
        for v in range(V):
            c, o = int(Onp[t, v]), int(s[t, v])
            log_p += gammaln(c + 1) - gammaln(o + 1) - gammaln(c - o + 1)
            for n in range(c):
                concept = n < o  # any fixed order of the exchangeable tokens
                log_p += np.log(((h.lambda_a + S1) if concept else (h.lambda_b + S0))
                                / (h.lambda_a + h.lambda_b + S1 + S0))
                if concept:
                    S1 += 1
                else:
                    log_p += np.log((m[v] + h.beta_bg) / (m.sum() + V * h.beta_bg))
                    m[v] += 1
                    S0 += 1
    got = log_switch_evidence(O, jnp.asarray(s, jnp.float32), h, jnp.ones(V, bool))
    np.testing.assert_allclose(float(got), log_p, rtol=1e-5)


def test_grid_evidence_matches_dense_dirichlet_multinomials():
    rng = np.random.default_rng(0)
    mask = jnp.arange(7) < 6  # a padded column: outside the vocabulary, never counted
    n = jnp.asarray(rng.integers(0, 4, (5, 7)) * np.asarray(mask), jnp.float32)
    grid = (0.05, 0.5, 2.0)
    got = log_dirichlet_multinomial_grid(n, mask[None, :], grid, 1.0, 16)
    C = jnp.zeros(5, jnp.int32)
    for g, value in zip(grid, np.asarray(got)):
        c = counts(jnp.zeros((5, 2)), n, jnp.arange(5), C, 5, 1)
        want = factor_terms(c, TINY._replace(L=5, K=1, beta0=g), mask)["beta0"]
        np.testing.assert_allclose(value, float(want), rtol=1e-5)


def test_fixed_prior_score_is_the_collapsed_joint():
    C, i = jnp.array([0, 0, 1, 1]), jnp.array([0, 1, 1, 0])
    assert float(log_joint_marginal(X, O, C, i, TINY, FIXED, None, 8)) == float(
        log_joint_collapsed(X, O, C, i, TINY))


def test_token_model_mixes_concept_and_background_words(switch_fit):
    theta = jax.tree.map(lambda a: a[0], switch_fit.state.theta)
    lam = np.exp(float(theta.log_lambda))
    want = np.log(lam * np.exp(theta.log_W) + (1 - lam) * np.exp(theta.log_W0))
    np.testing.assert_allclose(np.asarray(token_log_W(theta)), want, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.exp(np.asarray(token_log_W(theta))).sum(-1), 1.0, rtol=1e-5)
    assert np.isfinite(float(log_likelihood(theta, X, O)))


def test_switch_needs_whole_counts_and_the_collapsed_sampler():
    with pytest.raises(SpcoaError, match="collapsed"):
        fit(jax.random.key(0), X, O, TINY, chains=2, iterations=1, words="switch")
    with pytest.raises(SpcoaError, match="integer"):
        fit(jax.random.key(0), X, O * 0.5, TINY, chains=2, iterations=1, words="switch",
            sampler="collapsed")
    with pytest.raises(SpcoaError, match="β0"):
        fit(jax.random.key(0), X, O, TINY, chains=2, iterations=1, words="mi", prior=PRIOR)


def test_switch_starts():
    from spcoa_jax.concepts.fit import coin_starts
    from spcoa_jax.concepts.gibbs import Chain, init_state, sparse_words
    from spcoa_jax.concepts.switch import init_switches
    words, chain = sparse_words(O, 3), Chain("collapsed", 3, repeat=4)
    key = jax.random.key(4)
    background = init_state(key, X, O, TINY, None, chain, words, coin=False)
    coin = init_state(key, X, O, TINY, None, chain, words, coin=True)
    assert np.all(np.asarray(background.s) == 0)
    np.testing.assert_array_equal(coin.s, init_switches(jax.random.split(key)[1], words.count, 4))
    np.testing.assert_array_equal(coin.C, background.C)          # only the switches differ
    assert np.asarray(coin_starts(5, "mixed")).tolist() == [False, True, False, True, False]
    assert not np.any(coin_starts(3, "background")) and np.all(coin_starts(3, "coin"))
    with pytest.raises(SpcoaError, match="switch start"):
        fit(jax.random.key(0), X, O, TINY, chains=2, iterations=1, words="switch",
            sampler="collapsed", switch_start="heads")
