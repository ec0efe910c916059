"""The fixed-lag smoother against an exact grid-HMM fixed-lag smoother on a 1-D problem."""

import jax
import jax.numpy as jnp
import numpy as np

from kernels.resampling import systematic
from spcoa_jax.localize import smoother

S, T, LAG, M = 12, 14, 4, 20_000
STAY, OBS_SIGMA = 0.5, 1.5


def _hmm():
    """A walk on 0..S-1 (stay, or one step left/right, reflecting) seen with Gaussian noise."""
    P = np.zeros((S, S))
    for s in range(S):
        P[s, s] += STAY
        P[s, max(s - 1, 0)] += (1 - STAY) / 2
        P[s, min(s + 1, S - 1)] += (1 - STAY) / 2
    rng = np.random.default_rng(1)
    x = [S // 2]
    for _ in range(T - 1):
        x.append(rng.choice(S, p=P[x[-1]]))
    y = np.array(x) + rng.normal(0, OBS_SIGMA, T)
    lik = np.exp(-0.5 * ((y[:, None] - np.arange(S)[None]) / OBS_SIGMA) ** 2)
    return P, lik


def _exact_fixed_lag(P, lik):
    """E[x_{t-L} | y_{0:t}] by forward filtering and a backward pass over y_{t-L+1:t}."""
    alpha = np.zeros((T, S))
    a = np.zeros(S); a[S // 2] = 1.0
    for t in range(T):
        a = (a @ P if t else a) * lik[t]
        alpha[t] = a / a.sum()
    means, sds = [], []
    for t in range(T):
        s = max(t - LAG, 0)
        beta = np.ones(S)
        for r in range(t, s, -1):
            beta = P @ (lik[r] * beta)
        post = alpha[s] * beta
        post = post / post.sum()
        means.append(post @ np.arange(S))
        sds.append(np.sqrt(post @ np.arange(S) ** 2 - means[-1] ** 2))
    return np.array(means), np.array(sds)


def _particle_fixed_lag(key, P, lik):
    cdf = jnp.cumsum(jnp.asarray(P, jnp.float32), axis=1)
    log_lik = jnp.log(jnp.asarray(lik, jnp.float32))

    def step(carry, inputs):
        x, buffer = carry
        k_move, k_res, t, ll = inputs
        moved = jnp.sum(jax.random.uniform(k_move, (M, 1)) > cdf[x[:, 0].astype(int)], axis=1)
        x = jnp.where(t > 0, jnp.zeros_like(x).at[:, 0].set(moved.astype(jnp.float32)), x)
        log_w = ll[x[:, 0].astype(int)]
        log_w = log_w - jax.scipy.special.logsumexp(log_w)
        delayed, buffer = smoother.push(buffer, x, log_w)
        idx = systematic(k_res, log_w, M)
        return (x[idx], smoother.reindex(buffer, idx)), (delayed, log_w)

    x0 = jnp.zeros((M, 3)).at[:, 0].set(S // 2)
    keys = jax.random.split(key, 2 * T).reshape(2, T)
    (x, buffer), (delayed, _) = jax.lax.scan(
        step, (x0, smoother.init(LAG, x0)), (keys[0], keys[1], jnp.arange(T), log_lik))
    tail = smoother.flush(buffer, jnp.full(M, -jnp.log(M)))
    return np.asarray(smoother.assemble(delayed, tail)[:, 0])


def test_fixed_lag_smoother_matches_exact_grid_hmm():
    P, lik = _hmm()
    exact, sd = _exact_fixed_lag(P, lik)
    # got[s] = E[x_s | y_{0:s+L}] = exact[s+L] for every s that has L later steps.
    got = _particle_fixed_lag(jax.random.key(0), P, lik)
    # Monte Carlo error: posterior sd / sqrt(effective sample size); tracing L resampling steps
    # back costs at most ~10x in effective size here, and 5 sigma keeps the test from flaking.
    tol = 5 * np.maximum(sd[LAG:], 0.05) / np.sqrt(M / 10)
    np.testing.assert_array_less(np.abs(got[:T - LAG] - exact[LAG:]), tol)
    # Smoothing must differ from filtering where the lag adds information.
    assert np.max(np.abs(exact[LAG:] - _filtered(P, lik)[:T - LAG])) > 5 * tol.max()


def _filtered(P, lik):
    a = np.zeros(S); a[S // 2] = 1.0
    out = []
    for t in range(T):
        a = (a @ P if t else a) * lik[t]
        a = a / a.sum()
        out.append(a @ np.arange(S))
    return np.array(out)
