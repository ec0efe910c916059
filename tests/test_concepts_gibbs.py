"""The blocked Gibbs sampler against exact answers: brute-force enumeration of the collapsed
posterior of (C, i) on a tiny problem, the NIW closed form, degenerate inputs, reproducibility."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from spcoa_jax.concepts.fit import ModelSpec, fit
from spcoa_jax.concepts.gibbs import collapsed_concepts, sparse_words, words_bucket
from spcoa_jax.concepts.hyper import (
    ABSENT_LOG_W,
    Hyper,
    counts,
    log_joint_collapsed,
    niw_posterior,
    sample_theta,
)
from spcoa_jax.concepts.hyperprior import FIXED
from spcoa_jax.errors import SpcoaError

from enumeration import assert_chains_match, partition_posterior

TINY = Hyper(L=2, K=2, alpha=1.0, gamma=1.0, beta0=1.0, m0=(0.0, 0.0), kappa0=1.0,
             V0=((0.5, 0.0), (0.0, 0.5)), nu0=3.0)
PAPER = ModelSpec(TINY, "all", "blocked", FIXED)   # the paper's sampler, hyper-parameters fixed
COLLAPSED = PAPER._replace(sampler="collapsed")
X = jnp.array([[0.0, 0.1], [0.2, -0.1], [1.2, 1.0], [0.9, 1.3]])
O = jnp.array([[1.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 1.0, 1.0]])


CHAINS, SWEEPS = 4000, 25  # every fit of the TINY problem below shares this one compile


@pytest.fixture(scope="module")
def tiny_fit():
    with jax.debug_nans(True):
        return fit(jax.random.key(0), X, O, PAPER, chains=CHAINS, iterations=SWEEPS)


def test_chain_matches_enumerated_collapsed_posterior(tiny_fit):
    _assert_matches_enumeration(tiny_fit)


def test_collapsed_sampler_matches_enumerated_collapsed_posterior():
    # C_t drawn with W, φ, π integrated out: the same stationary distribution
    with jax.debug_nans(True):
        r = fit(jax.random.key(5), X, O, COLLAPSED, chains=CHAINS, iterations=SWEEPS)
    _assert_matches_enumeration(r)


def _assert_matches_enumeration(result):
    states = jnp.array(list(itertools.product(range(2), repeat=X.shape[0])))
    lj = jax.jit(jax.vmap(jax.vmap(lambda C, i: log_joint_collapsed(X, O, C, i, TINY),
                                   (None, 0)), (0, None)))(states, states)
    assert_chains_match(result.state.C, result.state.i, partition_posterior(lj, states))


def test_niw_posterior_matches_closed_form():
    rng = np.random.default_rng(0)
    x = rng.normal([3.0, -2.0], 0.5, (7, 2)).astype(np.float32)
    h = Hyper(L=1, K=2, m0=(1.0, 0.5), kappa0=0.3, V0=((0.2, 0.05), (0.05, 0.1)), nu0=4.0)
    i = jnp.array([0, 0, 0, 1, 1, 0, 0])
    c = counts(jnp.asarray(x), jnp.zeros((7, 1)), jnp.zeros(7, int), i, 1, 2)
    m_n, kappa_n, V_n, nu_n = (np.asarray(v, np.float64) for v in niw_posterior(c, h))
    m0, V0 = np.array(h.m0), np.array(h.V0)
    for k in range(2):
        xs = x[np.asarray(i) == k].astype(np.float64)
        n, xbar = len(xs), xs.mean(0)
        S = (xs - xbar).T @ (xs - xbar)
        np.testing.assert_allclose(kappa_n[k], h.kappa0 + n)
        np.testing.assert_allclose(nu_n[k], h.nu0 + n)
        np.testing.assert_allclose(m_n[k], (h.kappa0 * m0 + n * xbar) / (h.kappa0 + n), rtol=1e-5)
        V = V0 + S + h.kappa0 * n / (h.kappa0 + n) * np.outer(xbar - m0, xbar - m0)
        np.testing.assert_allclose(V_n[k], V, rtol=1e-4, atol=1e-6)


def test_padding_words_are_outside_the_model():
    # fit() pads O to a vocabulary bucket; masked out, the padding changes neither the
    # collapsed joint nor the W draws' distribution over the real words
    pad = jnp.pad(O, ((0, 0), (0, 5)))
    mask = jnp.arange(8) < 3
    C, i = jnp.array([0, 0, 1, 1]), jnp.array([0, 1, 1, 1])
    np.testing.assert_allclose(log_joint_collapsed(X, pad, C, i, TINY, mask),
                               log_joint_collapsed(X, O, C, i, TINY), rtol=1e-6)
    assert not np.isclose(log_joint_collapsed(X, pad, C, i, TINY),
                          log_joint_collapsed(X, O, C, i, TINY))
    n = 4000
    draw = jax.jit(jax.vmap(lambda k: sample_theta(k, counts(X, pad, C, i, 2, 2), TINY, mask)[0]))
    log_W = np.asarray(draw(jax.random.split(jax.random.key(7), n)).log_W, np.float64)
    assert (log_W[:, :, 3:] == np.float32(ABSENT_LOG_W)).all()
    W = np.exp(log_W[:, :, :3])
    np.testing.assert_allclose(W.sum(-1), 1.0, rtol=1e-5)
    # W_l ~ Dir(β0 + n_l) over the 3 words: its mean and a 5-sigma band of the sample mean
    a = TINY.beta0 + np.asarray(counts(X, O, C, i, 2, 2).n_lv, np.float64)
    mean = a / a.sum(-1, keepdims=True)
    sd = np.sqrt(mean * (1 - mean) / (a.sum(-1, keepdims=True) + 1))
    assert (np.abs(W.mean(0) - mean) < 5 * sd / np.sqrt(n)).all()


def _no_nan(r):
    for leaf in jax.tree.leaves((r.state, r.log_joint, r.log_likelihood)):
        assert np.isfinite(np.asarray(leaf, np.float64)).all()


def test_degenerate_inputs_have_no_nan(tiny_fit):
    _no_nan(tiny_fit)  # TINY: L, K = 2 > N = 1 below
    with jax.debug_nans(True):
        # one datum with one word
        _no_nan(fit(jax.random.key(1), jnp.array([[0.5, -1.0]]), jnp.ones((1, 1)), PAPER,
                    chains=2, iterations=3))
        # identical positions, an empty bag of words (same shapes as TINY: no new compile)
        x = jnp.ones((4, 2))
        o = O.at[1].set(0.0)
        r = fit(jax.random.key(2), x, o, PAPER, chains=CHAINS, iterations=SWEEPS)
        _no_nan(r)
        r2 = fit(jax.random.key(2), x, o, PAPER, chains=CHAINS, iterations=SWEEPS)
    assert np.array_equal(np.asarray(r.state.C), np.asarray(r2.state.C))
    assert np.array_equal(np.asarray(r.state.theta.mu), np.asarray(r2.state.theta.mu))


# A seed's chains give the same numbers on one and on four devices: checked end to end, fit
# included, by tests/test_experiments_run.py::test_four_devices_give_the_same_numbers.


def test_resample_positions_draws_the_product_gaussian():
    # eq. 21's step alone: x_t ~ N(x̂_t, s² I) N(μ_{i_t}, Σ_{i_t}), against the closed form
    from spcoa_jax.concepts.gibbs import resample_positions
    n, s = 20_000, 0.3
    Sigma = np.array([[[0.2, 0.05], [0.05, 0.1]], [[1.0, -0.3], [-0.3, 0.5]]])
    M = np.linalg.cholesky(np.linalg.inv(Sigma)[:, ::-1, ::-1])[:, ::-1, ::-1]  # upper factor
    mu = np.array([[1.0, -1.0], [-2.0, 0.5]])
    i = np.arange(n) % 2
    x_hat = np.tile([[0.5, 0.2], [-1.0, 1.0]], (n // 2, 1))
    x = np.asarray(jax.jit(resample_positions, static_argnums=5)(
        jax.random.key(4), jnp.asarray(x_hat, jnp.float32), jnp.asarray(i),
        jnp.asarray(mu, jnp.float32), jnp.asarray(M, jnp.float32), s), np.float64)
    for k in range(2):
        P = np.linalg.inv(Sigma[k]) + np.eye(2) / s ** 2
        cov = np.linalg.inv(P)
        mean = cov @ (x_hat[k] / s ** 2 + np.linalg.solve(Sigma[k], mu[k]))
        xk = x[i == k]
        for d in range(2):
            assert stats.kstest(xk[:, d], stats.norm(mean[d], np.sqrt(cov[d, d])).cdf).pvalue > 1e-3
        c = np.cov(xk.T)[0, 1]
        assert abs(c - cov[0, 1]) < 5 * np.sqrt((cov[0, 0] * cov[1, 1] + cov[0, 1] ** 2) / len(xk))


@pytest.mark.slow
def test_resample_x_chain_matches_quadrature_of_the_position_posterior():
    # One concept, one position distribution, 1-D: the chain's x_t marginals against
    # Gauss–Hermite quadrature of p(x | x̂) ∝ Π N(x_t | x̂_t, s²) · ∫ N(x | μ, Σ) NIW(μ, Σ).
    h = Hyper(L=1, K=1, m0=(0.0,), kappa0=1.0, V0=((0.5,),), nu0=3.0)
    x_hat, s = np.array([[-0.3], [0.4]]), 0.5
    O1 = jnp.zeros((2, 1))
    r = fit(jax.random.key(5), jnp.asarray(x_hat, jnp.float32), O1, PAPER._replace(hyper=h),
            chains=CHAINS, iterations=30, resample_x=True, x_sd=s)
    xs = np.asarray(r.state.x, np.float64)[:, :, 0]
    nodes, weights = np.polynomial.hermite.hermgauss(60)
    g1, g2 = np.meshgrid(nodes, nodes, indexing="ij")
    pts = np.stack([x_hat[0, 0] + np.sqrt(2) * s * g1.ravel(),
                    x_hat[1, 0] + np.sqrt(2) * s * g2.ravel()], 1)
    with jax.enable_x64(True):
        lj = np.asarray(jax.jit(jax.vmap(lambda p: log_joint_collapsed(
            p[:, None], jnp.zeros((2, 1)), jnp.zeros(2, int), jnp.zeros(2, int), h)))(
            jnp.asarray(pts)))
    w = np.outer(weights, weights).ravel() * np.exp(lj - lj.max())
    w /= w.sum()
    for t in range(2):
        mean = w @ pts[:, t]
        sd = np.sqrt(w @ (pts[:, t] - mean) ** 2)
        assert abs(xs[:, t].mean() - mean) < 5 * sd / np.sqrt(CHAINS)
        assert abs(xs[:, t].std() / sd - 1) < 5 / np.sqrt(2 * CHAINS)


def test_bad_x_sd_is_rejected():
    with pytest.raises(SpcoaError, match="x_sd"):
        fit(jax.random.key(0), X, O, PAPER, chains=2, iterations=1, resample_x=True, x_sd=0.0)


def test_collapsed_pass_without_words_is_the_pass_over_empty_bags():
    # J = 0 (fit's positions-only stage) leaves the word term out; with empty bags it is 0
    empty = jnp.zeros_like(O)
    assert words_bucket(empty) == 0 and words_bucket(O) == 8
    C0, i = jnp.array([0, 1, 0, 1]), jnp.array([1, 1, 0, 0])
    passes = [jax.jit(jax.vmap(lambda k: collapsed_concepts(k, C0, i, empty,
                                                            sparse_words(empty, J), TINY)))
              for J in (0, O.shape[1])]
    keys = jax.random.split(jax.random.key(3), 64)
    np.testing.assert_array_equal(passes[0](keys), passes[1](keys))
