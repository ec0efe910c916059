"""p(O_t | x_t, Θ) (eq. 23), the best word, MI word weights and Θ's store against brute force."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from spcoa_jax.concepts import likelihood
from spcoa_jax.concepts.hyper import Hyper, Theta
from spcoa_jax.concepts.store import load_theta, save_theta
from spcoa_jax.concepts.words import mi_word_weights
from spcoa_jax.errors import SpcoaError

# jitted once here: the eager op-by-op dispatch of these small graphs costs seconds per test
best_word = jax.jit(likelihood.best_word)
log_likelihood = jax.jit(likelihood.log_likelihood)
log_p_O_given_x = jax.jit(likelihood.log_p_O_given_x)
mi_word_weights = jax.jit(mi_word_weights, static_argnames="K")


def _theta(seed=0, L=3, K=4, V=5):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(K, 2, 2)) * 0.5
    Sigma = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(2)
    norm = lambda a: np.log(a / a.sum(-1, keepdims=True))
    return Theta(log_W=jnp.asarray(norm(rng.random((L, V))), jnp.float32),
                 mu=jnp.asarray(rng.normal(size=(K, 2)), jnp.float32),
                 Sigma=jnp.asarray(Sigma, jnp.float32),
                 log_phi=jnp.asarray(norm(rng.random((L, K))), jnp.float32),
                 log_pi=jnp.asarray(norm(rng.random(L)), jnp.float32))


def _brute(theta, O_t, x):
    t = jax.tree.map(lambda a: np.asarray(a, np.float64), theta)
    total = 0.0
    for l in range(t.log_W.shape[0]):
        pos = sum(np.exp(t.log_phi[l, k]) * stats.multivariate_normal(t.mu[k], t.Sigma[k]).pdf(x)
                  for k in range(t.mu.shape[0]))
        total += np.exp(O_t @ t.log_W[l]) * pos * np.exp(t.log_pi[l])
    return np.log(total)


def test_eq23_matches_brute_force():
    theta = _theta()
    O_t = jnp.array([1.0, 0.0, 2.0, 0.0, 1.0])
    xy = jnp.array([[0.0, 0.0], [1.0, -0.5], [-2.0, 1.5]])
    got = np.asarray(log_p_O_given_x(theta, O_t, xy))
    np.testing.assert_allclose(got, [_brute(theta, np.asarray(O_t), np.asarray(p)) for p in xy],
                               rtol=1e-4)
    far = log_p_O_given_x(theta, O_t, jnp.array([[1e3, 1e3]]))
    assert np.isfinite(np.asarray(far)).all()
    cond = log_p_O_given_x(theta, jnp.zeros(5), xy, conditional=True)
    np.testing.assert_allclose(np.asarray(cond), 0.0, atol=1e-5)  # an empty bag is certain


def test_robust_speech_likelihood_against_brute_force():
    """ε-mixture with the position-free marginal, conditional and joint, in float64 against
    scipy: (1 − ε) p(O | x) + ε p(O), that times p(x) for the joint, ε = 0 the plain values;
    p(O | Θ) is the joint's integral over x (Σ_l π_l p(O | W_l)); and no position loses more
    than log(1 + (1 − ε)/ε · max_l p(O | W_l) / p(O)) against another, even far from every
    place."""
    theta = _theta(2)
    O_t = jnp.array([0.0, 2.0, 0.0, 1.0, 0.0])
    xy = jnp.array([[0.0, 0.0], [1.0, -0.5], [-2.0, 1.5], [40.0, -30.0]])
    t = jax.tree.map(lambda a: np.asarray(a, np.float64), theta)
    O = np.asarray(O_t, np.float64)
    p_O_l = np.exp(t.log_W @ O)                                          # p(O | W_l)
    p_O = float(np.exp(t.log_pi) @ p_O_l)
    np.testing.assert_allclose(float(likelihood.log_p_O(theta, O_t)), np.log(p_O), rtol=1e-5)
    for x in np.asarray(xy[:3], np.float64):
        pos = np.array([sum(np.exp(t.log_phi[l, k]) * stats.multivariate_normal(t.mu[k], t.Sigma[k]).pdf(x)
                            for k in range(4)) for l in range(3)])           # p(x | C = l)
        p_x = float(np.exp(t.log_pi) @ pos)
        cond = float((np.exp(t.log_pi) * pos) @ p_O_l) / p_x
        for eps in (0.0, 0.1, 0.5):
            robust = (1 - eps) * cond + eps * p_O
            got_c = float(log_p_O_given_x(theta, O_t, jnp.asarray(x[None], jnp.float32), True, eps)[0])
            got_j = float(log_p_O_given_x(theta, O_t, jnp.asarray(x[None], jnp.float32), False, eps)[0])
            np.testing.assert_allclose([got_c, got_j], [np.log(robust), np.log(robust * p_x)],
                                       rtol=1e-4, atol=1e-4)
    # ε = 0 is eq. 23's value bit for bit (the joint and the conditional)
    np.testing.assert_array_equal(np.asarray(log_p_O_given_x(theta, O_t, xy, False, 0.0)),
                                  np.asarray(likelihood.log_p_O_given_x(theta, O_t, xy)))
    eps = 0.1
    bound = np.log1p((1 - eps) / eps * p_O_l.max() / p_O)
    got = np.asarray(log_p_O_given_x(theta, O_t, xy, True, eps))
    assert np.isfinite(got).all() and got.max() - got.min() <= bound + 1e-5
    assert np.all(got >= np.log(eps * p_O) - 1e-5)


def test_best_word_and_data_likelihood():
    theta = _theta(1)
    xy = jnp.array([[0.3, 0.2], [-1.0, 1.0]])
    t = jax.tree.map(lambda a: np.asarray(a, np.float64), theta)
    for m, p in enumerate(np.asarray(xy)):
        post = np.array([np.exp(t.log_pi[l]) * sum(
            np.exp(t.log_phi[l, k]) * stats.multivariate_normal(t.mu[k], t.Sigma[k]).pdf(p)
            for k in range(4)) for l in range(3)])
        assert int(best_word(theta, xy)[m]) == int(np.argmax(post @ np.exp(t.log_W)))
    O = jnp.array([[1.0, 0, 0, 0, 1], [0, 2.0, 0, 0, 0]])
    np.testing.assert_allclose(float(log_likelihood(theta, xy, O)),
                               sum(_brute(theta, np.asarray(o), np.asarray(p))
                                   for o, p in zip(O, xy)), rtol=1e-4)


def test_a_prior_draw_float32_cannot_factorise_counts_for_nothing():
    # an empty distribution's Σ from the NIW prior can be this ill-conditioned; its NaN must not
    # reach the sums over k (it once made a seed's best word wrong at every place)
    theta = _theta(1)
    wild = jnp.array([[3e8, 3e8], [3e8, 3e8 + 1.0]], jnp.float32)
    assert np.isnan(np.asarray(jnp.linalg.cholesky(wild))).any()
    broken = theta._replace(Sigma=theta.Sigma.at[2].set(wild))
    xy = jnp.array([[0.3, 0.2], [-1.0, 1.0]])
    log_n = np.asarray(likelihood.log_gaussian(broken, xy))
    assert np.all(log_n[:, 2] == -np.inf)
    np.testing.assert_allclose(log_n[:, [0, 1, 3]],
                               np.asarray(likelihood.log_gaussian(theta, xy))[:, [0, 1, 3]])
    assert np.all(np.isfinite(np.asarray(likelihood.log_position_given_concept(broken, xy))))
    assert np.array_equal(best_word(broken, xy),
                          best_word(theta._replace(log_phi=theta.log_phi.at[:, 2].set(-jnp.inf)),
                                    xy))


def test_draws_of_x_given_O_leave_out_a_sigma_float32_cannot_factorise():
    # such a Σ_k with a weight of 0.3 % once put NaN particles into a floor trial's cloud at an
    # utterance, and from there NaN into every particle: the draws and their density leave it
    # out, as if its weight were 0
    theta = _theta(1)
    wild = jnp.array([[3e8, 3e8], [3e8, 3e8 + 1.0]], jnp.float32)
    broken = theta._replace(Sigma=theta.Sigma.at[2].set(wild))
    without = theta._replace(log_phi=theta.log_phi.at[:, 2].set(-jnp.inf))
    O_t = jnp.array([1.0, 0.0, 2.0, 0.0, 1.0])
    draw = jax.jit(likelihood.sample_x_given_O, static_argnames="n")
    key = jax.random.key(3)
    got = np.asarray(draw(key, broken, O_t, n=4000))
    assert np.isfinite(got).all()
    np.testing.assert_array_equal(got, np.asarray(draw(key, without, O_t, n=4000)))
    xy = jnp.asarray(got[:5])
    np.testing.assert_allclose(np.asarray(likelihood.log_p_x_given_O(broken, O_t, xy)),
                               np.asarray(likelihood.log_p_x_given_O(without, O_t, xy)),
                               rtol=1e-6)


def test_mi_word_weights():
    i = jnp.array([0, 0, 1, 1, 2, 2])
    O = jnp.array([[1, 1, 0, 0], [1, 1, 0, 0], [0, 1, 1, 0], [0, 1, 1, 0], [0, 1, 1, 0],
                   [0, 1, 1, 0]], jnp.float32)
    w = np.asarray(mi_word_weights(O, i, K=3))
    # word 0 at one cluster; word 1 spread like the data; word 2 over two of three; word 3 unheard
    np.testing.assert_allclose(w, [1.0, 0.0, 1 - np.log(2) / np.log(3), 1.0], atol=1e-5)


def test_store_round_trip_and_errors(tmp_path):
    theta, h = _theta(), Hyper(L=3, K=4)
    save_theta(tmp_path, theta, ["a", "b", "c", "d", "e"], h)
    back, vocab, h2, _ = load_theta(tmp_path)
    assert vocab == ("a", "b", "c", "d", "e") and h2 == h
    for a, b in zip(theta, back):
        np.testing.assert_array_equal(np.asarray(a), b)
    assert not list(tmp_path.glob("*.tmp"))
    meta = json.loads((tmp_path / "theta.json").read_text())
    (tmp_path / "theta.json").write_text(json.dumps({**meta, "vocab": ["a"]}))
    with pytest.raises(SpcoaError, match="theta.json"):
        load_theta(tmp_path)
    with pytest.raises(SpcoaError, match="theta"):
        load_theta(tmp_path / "missing")


def test_sample_x_given_O_draws_eq23s_mixture():
    """p(x | O_t, Θ) ∝ Σ_l π_l p(O_t | W_l) Σ_k φ_lk N(x | μ_k, Σ_k) on two well-separated
    components: the share of draws at each and their means and covariances match the closed
    form, within 4 standard errors of n = 20,000 draws."""
    W = np.array([[0.7, 0.2, 0.1], [0.1, 0.3, 0.6]])
    phi = np.array([[0.9, 0.1], [0.2, 0.8]])
    pi_ = np.array([0.4, 0.6])
    mu = np.array([[0.0, 0.0], [10.0, 5.0]])
    Sigma = np.array([[[0.09, 0.03], [0.03, 0.04]], [[0.25, -0.1], [-0.1, 0.16]]])
    theta = Theta(jnp.log(jnp.asarray(W, jnp.float32)), jnp.asarray(mu, jnp.float32),
                  jnp.asarray(Sigma, jnp.float32), jnp.log(jnp.asarray(phi, jnp.float32)),
                  jnp.log(jnp.asarray(pi_, jnp.float32)))
    O_t = np.array([2.0, 0.0, 1.0])
    a = (pi_ * np.prod(W ** O_t, axis=1)) @ phi
    share = a / a.sum()
    n = 20_000
    draw = jax.jit(likelihood.sample_x_given_O, static_argnames="n")
    xy = np.asarray(draw(jax.random.key(0), theta, jnp.asarray(O_t, jnp.float32), n=n), np.float64)
    assert xy.shape == (n, 2) and np.isfinite(xy).all()
    k = (np.linalg.norm(xy - mu[1], axis=1) < np.linalg.norm(xy - mu[0], axis=1)).astype(int)
    for c in range(2):
        got = np.mean(k == c)
        assert abs(got - share[c]) < 4 * np.sqrt(share[c] * (1 - share[c]) / n), (c, got, share)
        x_c = xy[k == c]
        n_c = len(x_c)
        S = Sigma[c]
        np.testing.assert_array_less(np.abs(x_c.mean(0) - mu[c]), 4 * np.sqrt(np.diag(S) / n_c))
        # Var of a sample covariance entry of a Gaussian: (S_ii S_jj + S_ij^2) / n
        se = np.sqrt((np.outer(np.diag(S), np.diag(S)) + S ** 2) / n_c)
        np.testing.assert_array_less(np.abs(np.cov(x_c.T) - S), 4 * se)
    # eq. 23 again: the mixture weights are those that p(O_t | x) sums the Gaussians with
    log_a = np.asarray(likelihood.log_index_weights(theta, jnp.asarray(O_t, jnp.float32)))
    np.testing.assert_allclose(log_a, np.log(a), rtol=1e-5)
