"""Statistical tests of the kernels' samplers against scipy's exact distributions (fixed keys)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from kernels import samplers

N = 20_000
P_MIN = 1e-3  # fixed keys: deterministic; a correct sampler fails this at rate 1e-3 per key

log_gamma = jax.jit(samplers.log_gamma)
log_dirichlet = jax.jit(samplers.log_dirichlet)


@pytest.mark.parametrize("a", [0.01, 0.1, 0.5, 1.0, 3.7, 1000.0])
def test_log_gamma_matches_gamma_cdf(a):
    logg = np.asarray(log_gamma(jax.random.key(1), jnp.full((N,), a)), np.float64)
    assert np.isfinite(logg).all()
    u = stats.gamma.cdf(np.exp(logg), a)
    assert stats.kstest(u, "uniform").pvalue > P_MIN


def test_gamma_mixed_shapes_in_one_call():
    a = jnp.tile(jnp.array([0.03, 0.5, 2.0, 50.0]), N // 4)
    g = np.asarray(log_gamma(jax.random.key(2), a), np.float64).reshape(-1, 4)
    for j, aj in enumerate([0.03, 0.5, 2.0, 50.0]):
        assert stats.kstest(stats.gamma.cdf(np.exp(g[:, j]), aj), "uniform").pvalue > P_MIN


def test_dirichlet_moments():
    alpha = jnp.array([0.03, 0.5, 1.0, 4.0, 20.0])
    # float64 from log space: Beta(0.03, ·) puts ~7 % of its mass below float32's tiny
    p = np.exp(np.asarray(log_dirichlet(jax.random.key(3), jnp.tile(alpha, (N, 1))), np.float64))
    np.testing.assert_allclose(p.sum(1), 1.0, atol=1e-5)
    a = np.asarray(alpha, np.float64)
    mean = a / a.sum()
    var = mean * (1 - mean) / (a.sum() + 1)
    # standard error of a sample mean; 5 s.e. is a tolerance that a correct sampler never misses
    assert np.all(np.abs(p.mean(0) - mean) < 5 * np.sqrt(var / N))
    # Beta marginals: p_j ~ Beta(a_j, sum - a_j)
    for j in range(len(a)):
        assert stats.kstest(p[:, j], stats.beta(a[j], a.sum() - a[j]).cdf).pvalue > P_MIN


def test_log_dirichlet_tiny_concentration_stays_finite():
    lp = log_dirichlet(jax.random.key(4), jnp.full((100, 50), 0.01))
    assert np.isfinite(np.asarray(lp)).all()
    np.testing.assert_allclose(np.exp(jax.scipy.special.logsumexp(lp, axis=1)), 1.0, atol=1e-5)


def _outcomes(size, where, probs):
    p = np.zeros(size)
    p[where] = probs
    return p


@pytest.mark.parametrize("p, seed", [
    (_outcomes(7, [1, 3, 4, 5], [0.1, 0.25, 0.6, 0.05]), 5),  # the unrolled running-sum path
    (_outcomes(100, [3, 50, 99], [0.2, 0.5, 0.3]), 13),       # more than 64 outcomes: cumsum path
])
def test_categorical_matches_probabilities_and_skips_zero_weights(p, seed):
    logits = jnp.log(jnp.asarray(p, jnp.float32))
    draws = np.asarray(samplers.categorical(jax.random.key(seed), jnp.tile(logits, (N, 1))))
    counts = np.bincount(draws, minlength=len(p))
    assert counts[p == 0].sum() == 0
    assert stats.chisquare(counts[p > 0], N * p[p > 0]).pvalue > P_MIN


def test_philox_matches_known_answers():
    # Random123's known-answer vectors for Philox-4x32-10: (key, counter) -> output
    kat = [((0, 0), (0, 0, 0, 0), (0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8)),
           ((0xffffffff,) * 2, (0xffffffff,) * 4, (0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd)),
           ((0xa4093822, 0x299f31d0), (0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344),
            (0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1))]
    for key, counter, expected in kat:
        out = jax.jit(samplers._philox)(*(jnp.asarray([v], jnp.uint32) for v in key + counter))
        assert [int(o[0]) for o in out] == list(expected)


def test_random_words_are_uniform_and_independent():
    w = [np.asarray(v, np.float64) for v in jax.jit(samplers.random_words, static_argnums=1)(
        jax.random.key(14), (N,))]
    u = [(v + 0.5) / 2.0 ** 32 for v in w]
    for v in u:
        assert stats.kstest(v, "uniform").pvalue > P_MIN
    # the four words of a block, and neighbouring blocks, are uncorrelated (s.e. 1/sqrt(N))
    c = np.corrcoef(np.stack(u + [np.roll(u[0], 1)]))
    assert np.all(np.abs(c[np.triu_indices(5, 1)]) < 5 / np.sqrt(N))


def test_pooled_words_are_the_separate_calls_words():
    """log_gamma's retry rounds take their words from one pooled hash: they must be exactly
    the words each round's own random_words call would give."""
    keys = jax.random.split(jax.random.key(15), 3)
    sizes = (384, 192, 24)
    pooled = jax.jit(samplers._pooled_words, static_argnums=1)(keys, sizes)
    separate = [np.concatenate([np.asarray(samplers.random_words(k, (n,))[j])
                                for k, n in zip(keys, sizes)]) for j in range(3)]
    assert len(pooled) == 3
    for p, s in zip(pooled, separate):
        np.testing.assert_array_equal(np.asarray(p), s)


def test_categorical_extreme_logits():
    logits = jnp.array([[-1e30, 0.0, -1e30], [-200.0, -100.0, -1e4]])
    d = samplers.categorical(jax.random.key(6), logits)
    assert d.tolist() == [1, 1]


def test_inverse_wishart_marginal_and_mean():
    nu, Psi = 7.0, np.array([[2.0, 0.6], [0.6, 1.0]])
    S = np.asarray(jax.jit(samplers.inverse_wishart)(jax.random.key(7), jnp.full((N,), nu),
                                            jnp.tile(jnp.asarray(Psi, jnp.float32), (N, 1, 1))),
                   np.float64)
    np.testing.assert_allclose(S, np.swapaxes(S, 1, 2), atol=1e-5)
    assert np.all(np.linalg.eigvalsh(S) > 0)
    # Σ_jj ~ InvGamma((nu - d + 1)/2, Psi_jj / 2)
    for j in range(2):
        ig = stats.invgamma((nu - 1) / 2, scale=Psi[j, j] / 2)
        assert stats.kstest(S[:, j, j], ig.cdf).pvalue > P_MIN
    # E[Σ] = Psi / (nu - d - 1); compare the off-diagonal against its standard error
    off = S[:, 0, 1]
    assert abs(off.mean() - Psi[0, 1] / (nu - 3)) < 5 * off.std() / np.sqrt(N)


def test_inverse_wishart_factors_consistent():
    nu = jnp.array([3.0, 40.0])
    Psi = jnp.array([[[0.1, 0.0], [0.0, 0.1]], [[3.0, -1.0], [-1.0, 2.0]]])
    key = jax.random.key(8)
    M, M_inv = jax.jit(samplers.inverse_wishart_factors)(key, nu, Psi)
    S = jax.jit(samplers.inverse_wishart)(key, nu, Psi)
    M, M_inv, S = (np.asarray(v, np.float64) for v in (M, M_inv, S))
    np.testing.assert_allclose(np.linalg.inv(S), M @ np.swapaxes(M, 1, 2), rtol=1e-4)
    np.testing.assert_allclose(M @ M_inv, np.broadcast_to(np.eye(2), M.shape), atol=1e-5)
    assert np.all(np.tril(M, -1) == 0) and np.all(np.diagonal(M, axis1=1, axis2=2) > 0)


def test_gaussian_information_moments():
    P = np.array([[4.0, 1.5], [1.5, 2.0]])
    h = np.array([1.0, -2.0])
    x = np.asarray(jax.jit(samplers.gaussian_information)(
        jax.random.key(11), jnp.tile(jnp.asarray(P, jnp.float32), (N, 1, 1)),
        jnp.tile(jnp.asarray(h, jnp.float32), (N, 1))), np.float64)
    cov = np.linalg.inv(P)
    mean = cov @ h
    for j in range(2):
        assert stats.kstest(x[:, j], stats.norm(mean[j], np.sqrt(cov[j, j])).cdf).pvalue > P_MIN
    # the correlation's sampling error is (1 - rho²)/sqrt(N); 5 of those
    rho = cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1])
    assert abs(np.corrcoef(x.T)[0, 1] - rho) < 5 * (1 - rho ** 2) / np.sqrt(N)


def test_tiny_matmul_matches_numpy_under_jit():
    rng = np.random.default_rng(12)
    A, B = rng.normal(size=(50, 2, 3)), rng.normal(size=(50, 3, 2))
    v = rng.normal(size=(50, 3))
    f = jax.jit(lambda A, B, v: (-0.5 * samplers.tiny_matmul(A, B), samplers.tiny_matvec(A, v)))
    AB, Av = f(*(jnp.asarray(a, jnp.float32) for a in (A, B, v)))
    np.testing.assert_allclose(np.asarray(AB), -0.5 * A @ B, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(Av), np.einsum("kij,kj->ki", A, v), rtol=1e-5, atol=1e-5)


def test_uniforms_and_normals_match_their_cdfs():
    u = np.asarray(jax.jit(samplers.uniforms, static_argnums=1)(jax.random.key(9), (N,)), np.float64)
    assert u.min() > 0 and u.max() < 1
    assert stats.kstest(u, "uniform").pvalue > P_MIN
    z = np.asarray(jax.jit(samplers.normals, static_argnums=1)(jax.random.key(10), (N,)), np.float64)
    assert np.isfinite(z).all()
    assert stats.kstest(z, "norm").pvalue > P_MIN
