"""Resampling schemes: unbiased copy counts, the schemes' count bounds, exact count distributions
where they have one, zero weights never drawn, ESS, and the ESS-triggered helper."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from kernels.resampling import RESAMPLERS, ess, resample_if_needed

SCHEMES = sorted(RESAMPLERS)
KEYS = 4000  # repetitions for the statistical tests
M, N = 10, 37  # one shape for every small test, so each scheme compiles once


def _log(w):
    with np.errstate(divide="ignore"):
        return jnp.asarray(np.log(np.asarray(w, np.float64)), jnp.float32)


@functools.cache
def _draw(scheme, num_samples):
    return jax.jit(jax.vmap(RESAMPLERS[scheme], in_axes=(0, None, None)), static_argnums=2)


def _counts(scheme, log_w, num_samples=N, seed=0):
    """Copy counts [KEYS, M] of every particle over independent keys."""
    keys = jax.random.split(jax.random.key(seed), KEYS)
    idx = np.asarray(_draw(scheme, num_samples)(keys, log_w, num_samples))
    return np.stack([np.bincount(row, minlength=log_w.shape[0]) for row in idx])


# Zeros at the start, middle and end, weights far from multiples of 1/N.
WEIGHTS = np.array([0.0, 0.031, 0.2, 0.0, 0.0, 0.387, 0.0113, 0.12, 0.2507, 0.0])
WEIGHTS = WEIGHTS / WEIGHTS.sum()


@pytest.mark.parametrize("scheme", SCHEMES)
def test_expected_copies_are_n_w(scheme):
    counts = _counts(scheme, _log(WEIGHTS))
    assert np.all(counts.sum(axis=1) == N)
    nw = N * WEIGHTS
    frac = nw - np.floor(nw)
    # Per-key variance: systematic counts are ⌊Nw⌋ or ⌈Nw⌉ (variance f(1-f)); the others are at
    # most multinomial's N w (1 - w). 5 standard errors of the mean over KEYS keys.
    var = frac * (1 - frac) if scheme == "systematic" else nw * (1 - WEIGHTS)
    tol = 5 * np.sqrt(var / KEYS) + 1e-9
    np.testing.assert_array_less(np.abs(counts.mean(axis=0) - nw), tol)
    # zero weights are never drawn, every positive one is (the smallest has N w = 0.42)
    assert np.all(counts[:, WEIGHTS == 0] == 0)
    assert np.all(counts[:, WEIGHTS > 0].max(axis=0) > 0)


def test_systematic_counts_are_floor_or_ceil():
    counts = _counts("systematic", _log(WEIGHTS))
    nw = N * WEIGHTS
    assert np.all((counts == np.floor(nw)) | (counts == np.ceil(nw)))
    # both values occur for every particle with a fractional share
    for i in np.flatnonzero(WEIGHTS):
        assert {np.floor(nw[i]), np.ceil(nw[i])} == set(np.unique(counts[:, i]))


def test_stratified_counts_within_one_of_floor_ceil():
    counts = _counts("stratified", _log(WEIGHTS))
    nw = N * WEIGHTS
    assert np.all(counts >= np.floor(nw) - 1) and np.all(counts <= np.ceil(nw) + 1)


def _chi2_binomial(counts, n, p):
    """p-value of observed counts against Binomial(n, p), tails folded into bins of expected >= 5."""
    dist = stats.binom(n, p)
    support = np.arange(n + 1)
    ok = support[dist.pmf(support) * len(counts) >= 5]
    lo, hi = ok[0], ok[-1]
    f_obs = np.bincount(np.clip(counts, lo, hi) - lo, minlength=hi - lo + 1)
    probs = dist.pmf(np.arange(lo, hi + 1))
    probs[0], probs[-1] = dist.cdf(lo), dist.sf(hi - 1)
    return stats.chisquare(f_obs, probs * len(counts)).pvalue


def test_multinomial_counts_are_binomial():
    counts = _counts("multinomial", _log(WEIGHTS))
    for i in np.flatnonzero(WEIGHTS):
        assert _chi2_binomial(counts[:, i], N, WEIGHTS[i]) > 1e-3


def test_residual_counts_are_floor_plus_binomial_remainder():
    counts = _counts("residual", _log(WEIGHTS))
    nw = N * WEIGHTS
    floor = np.floor(nw)
    rest = int(N - floor.sum())
    assert np.all(counts >= floor)
    for i in np.flatnonzero(WEIGHTS):
        extra = counts[:, i] - int(floor[i])
        assert _chi2_binomial(extra, rest, (nw[i] - floor[i]) / rest) > 1e-3


@pytest.mark.parametrize("scheme", SCHEMES)
def test_one_particle_holds_all_weight(scheme):
    log_w = jnp.full(M, -jnp.inf).at[7].set(3.0)
    idx = RESAMPLERS[scheme](jax.random.key(3), log_w, N)
    assert idx.shape == (N,) and idx.dtype == jnp.int32
    assert np.all(np.asarray(idx) == 7)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_weights_below_float32_range_and_shift_invariance(scheme):
    # exp(-200) underflows to 0 after the max shift; a shift of +1e4 must not overflow.
    log_w = jnp.full(M, -jnp.inf).at[:3].set(jnp.asarray([1e4, 1e4 - 200.0, 1e4 + np.log(3.0)]))
    counts = _counts(scheme, log_w, seed=4)
    assert np.all(counts[:, 1] == 0) and np.all(counts[:, 3:] == 0)
    share = counts[:, 2].mean() / N
    assert share == pytest.approx(0.75, abs=5 * np.sqrt(0.75 * 0.25 / N / KEYS))


@pytest.mark.parametrize("scheme", SCHEMES)
def test_float32_weights_summing_slightly_under_one(scheme):
    u = np.random.default_rng(7).uniform(0.2, 1, size=M).astype(np.float32)
    w = u / u.sum(dtype=np.float32)
    assert w.sum(dtype=np.float32) < 1
    counts = _counts(scheme, jnp.log(jnp.asarray(w)), seed=5)
    assert np.all(counts.sum(axis=1) == N) and np.all(counts.max(axis=0) > 0)
    if scheme == "systematic":
        nw = N * w.astype(np.float64)
        assert np.all((counts == np.floor(nw)) | (counts == np.ceil(nw)))


@pytest.mark.parametrize("scheme", SCHEMES)
def test_all_minus_inf_is_uniform(scheme):
    counts = _counts(scheme, jnp.full(M, -jnp.inf), seed=6)
    assert np.all(counts.sum(axis=1) == N)
    tol = 5 * np.sqrt(N * (1 / M) * (1 - 1 / M) / KEYS)
    np.testing.assert_allclose(counts.mean(axis=0), N / M, atol=tol)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_large_population_float32(scheme):
    """20,000 particles, a third at zero weight, the rest over a wide range of weights."""
    m = 20_000
    k1, k2, k3 = jax.random.split(jax.random.key(6), 3)
    log_w = 4.0 * jax.random.normal(k1, (m,))
    log_w = jnp.where(jax.random.uniform(k2, (m,)) < 1 / 3, -jnp.inf, log_w)
    counts = np.bincount(np.asarray(RESAMPLERS[scheme](k3, log_w, m)), minlength=m)
    w = np.exp(np.asarray(log_w, np.float64) - np.max(np.asarray(log_w, np.float64)))
    w /= w.sum()
    assert counts.sum() == m and np.all(counts[w == 0] == 0)
    if scheme == "systematic":
        nw = m * w
        # float32 cumulative weights resolve N·cdf to about 1/500 of a copy at this size
        assert np.all(counts >= np.floor(nw - 0.02)) and np.all(counts <= np.ceil(nw + 0.02))


@pytest.mark.parametrize("scheme", SCHEMES)
def test_bad_arguments(scheme):
    with pytest.raises(ValueError, match="log_w"):
        RESAMPLERS[scheme](jax.random.key(0), jnp.zeros((2, 3)), 4)
    with pytest.raises(ValueError, match="num_samples"):
        RESAMPLERS[scheme](jax.random.key(0), jnp.zeros(3), 0)


def test_ess():
    assert float(ess(jnp.zeros(1000))) == pytest.approx(1000, rel=1e-5)
    assert float(ess(jnp.full(10, -jnp.inf).at[3].set(-50.0))) == pytest.approx(1.0, rel=1e-6)
    assert float(ess(jnp.full(4, -jnp.inf))) == 0.0
    lw = np.random.default_rng(0).normal(size=200) * 2
    w = np.exp(lw)
    oracle = w.sum() ** 2 / (w ** 2).sum()
    assert float(ess(jnp.asarray(lw + 300.0, jnp.float32))) == pytest.approx(oracle, rel=1e-4)
    with jax.debug_nans(True):
        ess(jnp.full(4, -jnp.inf))


def test_resample_if_needed_only_below_threshold():
    key = jax.random.key(8)
    flat = jnp.full(6, -1.0)
    idx, lw = jax.jit(resample_if_needed)(key, flat)
    np.testing.assert_array_equal(idx, np.arange(6))
    np.testing.assert_array_equal(lw, flat)

    peaked = jnp.asarray([0.0, -8.0, -8.0, -8.0, -8.0, -jnp.inf])
    idx, lw = jax.jit(resample_if_needed, static_argnames="scheme")(key, peaked, scheme="residual")
    assert np.all(np.asarray(idx) == 0)
    np.testing.assert_allclose(lw, np.full(6, -np.log(6)), rtol=1e-6)


def test_resample_if_needed_vmaps_over_mixed_batch():
    batch = jnp.stack([jnp.zeros(8), jnp.full(8, -jnp.inf).at[5].set(0.0)])
    keys = jax.random.split(jax.random.key(9), 2)
    idx, lw = jax.jit(jax.vmap(lambda k, l: resample_if_needed(k, l, 0.9)))(keys, batch)
    np.testing.assert_array_equal(idx[0], np.arange(8))
    np.testing.assert_array_equal(lw[0], np.zeros(8))
    np.testing.assert_array_equal(idx[1], np.full(8, 5))
    np.testing.assert_allclose(lw[1], np.full(8, -np.log(8)), rtol=1e-6)
