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

from spcoa_jax.concepts.diagnostics import split_rhat
from spcoa_jax.concepts.fit import ModelSpec, fit
from spcoa_jax.concepts.hyper import Hyper, counts, factor_terms, log_joint_collapsed
from spcoa_jax.concepts.hyperprior import (
    FIXED,
    HyperPrior,
    log_dirichlet_multinomial_grid,
    log_joint_marginal,
)
from spcoa_jax.concepts.likelihood import log_likelihood, token_log_W
from spcoa_jax.concepts.switch import log_switch_evidence
from spcoa_jax.errors import SpcoaError

from enumeration import assert_chains_match, assert_draws_match, partition_posterior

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
    return fit(jax.random.key(11), X, O, ModelSpec(TINY, "switch", "collapsed", PRIOR,
                                                    switch_start="coin"),
               chains=CHAINS, iterations=SWEEPS, trace=True)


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
        fit(jax.random.key(0), X, O, ModelSpec(TINY, "switch", "blocked"), chains=2,
            iterations=1)
    with pytest.raises(SpcoaError, match="integer"):
        fit(jax.random.key(0), X, O * 0.5, ModelSpec(TINY, "switch", "collapsed"), chains=2,
            iterations=1)
    with pytest.raises(SpcoaError, match="β0"):
        fit(jax.random.key(0), X, O, ModelSpec(TINY, "mi", "blocked", PRIOR), chains=2,
            iterations=1)


def test_switch_starts():
    from spcoa_jax.concepts.fit import chain_starts
    from spcoa_jax.concepts.gibbs import BACKGROUND, COIN, RARE, Chain, init_state, sparse_words
    from spcoa_jax.concepts.switch import init_switches
    words, chain = sparse_words(O, 3), Chain("collapsed", 3, max_repeat=4)
    key = jax.random.key(4)
    background = init_state(key, X, O, TINY, None, chain, words, start=BACKGROUND)
    coin = init_state(key, X, O, TINY, None, chain, words, start=COIN)
    assert np.all(np.asarray(background.switches) == 0)
    np.testing.assert_array_equal(coin.switches,
                                  init_switches(jax.random.split(key)[1], words.count, 4))
    np.testing.assert_array_equal(coin.C, background.C)          # only the switches differ
    assert np.asarray(chain_starts(5, "mixed")).tolist() == [0, 1, 0, 1, 0]
    assert np.all(chain_starts(3, "background") == BACKGROUND)
    assert np.all(chain_starts(3, "coin") == COIN)
    assert np.asarray(chain_starts(4, "rare")).tolist() == [RARE, COIN, RARE, COIN]
    with pytest.raises(SpcoaError, match="switch start"):
        fit(jax.random.key(0), X, O, ModelSpec(TINY, "switch", switch_start="heads"), chains=2,
            iterations=1)


def test_rarest_word_start_puts_each_utterance_with_its_rarest_word():
    from spcoa_jax.concepts.gibbs import sparse_words
    from spcoa_jax.concepts.switch import rarest_word_start
    # word 0 in 3 utterances (a phrase word), words 1 and 2 in 2 each (names)
    O4 = jnp.array([[1.0, 1, 0], [1, 1, 0], [1, 0, 1], [0, 0, 2]])
    words = sparse_words(O4, 3)
    C, s = rarest_word_start(words.index, words.count, 3, L=5)
    assert np.asarray(C).tolist() == [0, 0, 1, 1]               # by name; distinct names apart
    concept = np.zeros((4, 3))
    np.put_along_axis(concept, np.asarray(words.index), np.asarray(s), 1)
    np.testing.assert_array_equal(concept, [[0, 1, 0], [0, 1, 0], [0, 0, 1], [0, 0, 2]])


# --- the template model: the background a mixture of G sentence templates ------------------

TEMPLATES = 2
TPRIOR = HyperPrior(beta0=None, V0=(0.1, 0.5, 2.0), beta_bg=(0.2, 1.0, 3.0))


def _template_grid():
    """[C, i, g] log p(x, O, C, i, g) with the switches, Θ, ψ, ρ, λ and the grids summed out."""
    states = jnp.array(list(itertools.product(range(2), repeat=X.shape[0])))
    tables = _switch_tables()
    mask = jnp.ones(O.shape[1], bool)

    def lj(C, i, g):
        def one(s):
            return (log_joint_marginal(X, s, C, i, TINY, TPRIOR, None, 8)
                    + log_switch_evidence(O, s, TINY._replace(G=TEMPLATES), mask, g, TEMPLATES,
                                          TPRIOR.beta_bg, 8))
        return jax.nn.logsumexp(jax.vmap(one)(tables))

    grid = jax.jit(jax.vmap(jax.vmap(jax.vmap(lj, (None, None, 0)), (None, 0, None)),
                            (0, None, None)))(states, states, states)
    return np.asarray(grid, np.float64), states


@pytest.fixture(scope="module")
def template_fit():
    """The template model (G = 2) with hyper-priors on V0 and β_bg, from both starts."""
    return fit(jax.random.key(12), X, O, ModelSpec(TINY._replace(G=TEMPLATES), "templates",
                                                    "collapsed", TPRIOR, switch_start="rare"),
               chains=CHAINS, iterations=SWEEPS)


@pytest.mark.slow
def test_template_chains_match_enumerated_posterior(template_fit):
    # the chi-square of (C, i, g), each partition up to its labels, against the enumeration
    from enumeration import canonical
    grid, states = _template_grid()
    p = np.exp(grid - np.logaddexp.reduce(grid, axis=None))
    exact = {}
    for a, C in enumerate(np.asarray(states)):
        for b, i in enumerate(np.asarray(states)):
            for c, g in enumerate(np.asarray(states)):
                key = (canonical(C), canonical(i), canonical(g))
                exact[key] = exact.get(key, 0.0) + p[a, b, c]
    state = template_fit.state
    assert_draws_match(np.asarray(state.C), np.asarray(state.i), np.asarray(state.template),
                       exact=exact, min_cells=20)   # the test has power over many cells


def test_template_evidence_is_the_product_of_sequential_predictives():
    # p(background words, switches, g) utterance by utterance: the templates' urn (η/G), then
    # each background token from its template's Pólya urn
    s = np.array([[1, 0, 0], [0, 0, 0], [0, 1, 0], [0, 0, 1]], np.float64)
    g = np.array([0, 1, 1, 0])
    Onp = np.asarray(O, np.float64)
    V, h = Onp.shape[1], TINY._replace(G=TEMPLATES, eta=0.7)
    one = float(log_switch_evidence(O, jnp.asarray(s, jnp.float32), h, jnp.ones(V, bool)))
    # one template: the switch model's evidence; the same utterances split over two templates
    # change its background urns and add the templates' own urn
    log_p, u = 0.0, np.zeros(TEMPLATES)
    for t in range(4):
        log_p += np.log((u[g[t]] + h.eta / TEMPLATES) / (u.sum() + h.eta))
        u[g[t]] += 1
    m = np.zeros((TEMPLATES, V))
    for t in range(4):
        for v in range(V):
            for _ in range(int(Onp[t, v] - s[t, v])):
                log_p += np.log((m[g[t], v] + h.beta_bg) / (m[g[t]].sum() + V * h.beta_bg))
                m[g[t], v] += 1
    # the switch model's terms other than its single background urn
    m1 = np.zeros(V)
    single = 0.0
    for t in range(4):
        for v in range(V):
            for _ in range(int(Onp[t, v] - s[t, v])):
                single += np.log((m1[v] + h.beta_bg) / (m1.sum() + V * h.beta_bg))
                m1[v] += 1
    got = log_switch_evidence(O, jnp.asarray(s, jnp.float32), h, jnp.ones(V, bool),
                              jnp.asarray(g), TEMPLATES)
    np.testing.assert_allclose(float(got), one - single + log_p, rtol=1e-5)


def test_template_background_is_the_mixture_of_its_templates(template_fit):
    theta = jax.tree.map(lambda a: a[0], template_fit.state.theta)
    np.testing.assert_allclose(np.exp(np.asarray(theta.log_W0)).sum(), 1.0, rtol=1e-5)
    np.testing.assert_allclose(np.exp(np.asarray(token_log_W(theta))).sum(-1), 1.0, rtol=1e-5)
    assert template_fit.state.template.shape == (CHAINS, X.shape[0])


def test_shared_top_words_tells_templates_from_names():
    from spcoa_jax.experiments.learning import learning_warnings, shared_top_words
    C = jnp.array([0, 0, 1, 2, 3])
    names = jnp.log(jnp.eye(5)[:4] * 0.9 + 0.02)        # concept l's top word is word l
    templates = names.at[:, 4].set(0.0)                  # word 4 on top of every concept
    assert shared_top_words(names, C, 5) == 0.0
    assert shared_top_words(templates, C, 5) == 1.0
    scores = {"shared_top_words": [1.0], "selection_gap": [0.5], "log_joint_spread": [3.0]}
    assert len(learning_warnings(scores)) == 2
    assert learning_warnings({**scores, "shared_top_words": [0.0], "selection_gap": [9.0]}) == []
