"""Using Θ: position log-densities, p(O_t | x_t, Θ) for a batch of positions (eq. 23), draws
from the positions a bag of words points to, the best word for a position, and the
log-likelihood of the teaching data under Θ.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.scipy.special import logsumexp

from spcoa_jax.concepts.hyper import Theta


def token_log_W(theta: Theta):
    """[L, V] log p(w | C = l, Θ) of a heard token: W_l, or under the switch model
    (:mod:`~spcoa_jax.concepts.switch`) λ W_l + (1 − λ) W_0."""
    if theta.log_W0 is None:
        return theta.log_W
    return jnp.logaddexp(theta.log_lambda + theta.log_W,
                         jnp.log1p(-jnp.exp(theta.log_lambda)) + theta.log_W0)


def log_gaussian(theta: Theta, xy):
    """[M, K] log N(x_m | μ_k, Σ_k) for positions xy [M, D]; −inf for a Σ_k that float32 cannot
    factorise. Such Σ_k are draws of an empty distribution from the NIW prior (ν0 = 2 in two
    dimensions has heavy tails: entries of 10⁸ m² with a condition number past 10⁷ happen), whose
    NaN would otherwise poison every sum over k (a seed of SIGVerseV2 scored name PAR 0.1 at
    every spot); at a real position their density is negligible anyway."""
    D = xy.shape[-1]
    chol = jnp.linalg.cholesky(theta.Sigma)
    # whiten with the K small inverse factors once, then one batched product over the M points
    # (a triangular solve per point is what made concept-aided MCL slow)
    inv = jax.scipy.linalg.solve_triangular(chol, jnp.broadcast_to(jnp.eye(D), chol.shape), lower=True)
    white = jnp.einsum("kij,mkj->mki", inv, xy[:, None, :] - theta.mu[None, :, :])  # [M, K, D]
    maha = jnp.sum(white * white, axis=-1)                                          # [M, K]
    log_det = 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol, axis1=-2, axis2=-1)), axis=-1)
    log_n = -0.5 * (maha + log_det[None, :] + D * jnp.log(2.0 * jnp.pi))
    return jnp.where(jnp.isnan(log_n), -jnp.inf, log_n)


def log_position_given_concept(theta: Theta, xy):
    """[M, L] log p(x_m | C = l, Θ) = log Σ_k φ_lk N(x_m | μ_k, Σ_k) (inner sum of eq. 23)."""
    return logsumexp(log_gaussian(theta, xy)[:, None, :] + theta.log_phi[None, :, :], axis=-1)


def log_p_O_given_x(theta: Theta, O_t, xy, conditional=False, epsilon=0.0):
    """[M] log p(O_t | x_m, Θ) of eq. 23 for one bag of words O_t [V] and positions xy [M, D].

    As in the paper, Σ_l p(O_t | W_l) Σ_k p(x | μ_k, Σ_k) φ_lk π_l, which is p(O_t, x | Θ) and
    so also favours positions near any learned place; ``conditional=True`` divides by p(x | Θ)
    to give the proper conditional. The multinomial coefficient of O_t (constant in x) is omitted.
    The sums are swapped, Σ_k N(x | μ_k, Σ_k) Σ_l φ_lk π_l p(O_t | W_l), so the concept sum is
    done once per utterance, not per particle (MCL calls this for M particles every step).

    ``epsilon`` > 0 is the robust model of a misrecognized utterance: with probability ε the
    heard words carry no place information and are drawn from their marginal p(O_t | Θ)
    (:func:`log_p_O`), so the conditional becomes (1 − ε) p(O_t | x, Θ) + ε p(O_t | Θ), and the
    joint that times p(x | Θ). The conditional then weights no position below another by more
    than log(1 + (1 − ε) / ε · max_l p(O_t | W_l) / p(O_t | Θ)). ``conditional`` and ``epsilon`` may
    be arrays (they select by ``where``, so new values reuse compiled code); ε = 0 gives eq. 23's
    value exactly.
    """
    log_n = log_gaussian(theta, xy)                                            # [M, K]
    log_joint = logsumexp(log_n + log_index_weights(theta, O_t), axis=-1)
    log_x = logsumexp(log_n + log_index_weights(theta, jnp.zeros_like(O_t)), axis=-1)
    eps = jnp.asarray(epsilon, log_joint.dtype)
    robust = jnp.logaddexp(jnp.log1p(-eps) + log_joint - log_x, jnp.log(eps) + log_p_O(theta, O_t))
    return jnp.where(conditional, jnp.where(eps > 0, robust, log_joint - log_x),
                     jnp.where(eps > 0, robust + log_x, log_joint))


def log_p_O(theta: Theta, O_t):
    """[] log p(O_t | Θ) = log Σ_l π_l p(O_t | W_l): eq. 23 integrated over x, what the words
    say with no position (multinomial coefficient omitted, as there)."""
    return logsumexp(theta.log_pi + token_log_W(theta) @ O_t)


def log_index_weights(theta: Theta, O_t):
    """[K] log Σ_l π_l p(O_t | W_l) φ_lk: eq. 23's weight of position distribution k, so that
    p(O_t, x | Θ) = Σ_k (this)_k N(x | μ_k, Σ_k) (multinomial coefficient omitted)."""
    per_concept = (theta.log_phi + theta.log_pi[:, None]
                   + (token_log_W(theta) @ O_t)[:, None])                          # [L, K]
    return logsumexp(per_concept, axis=0)


def _drawable_weights(theta: Theta, O_t):
    """(log a [K], chol [K, D, D]): :func:`log_index_weights` with −inf for a Σ_k that float32
    cannot factorise (as :func:`log_gaussian` scores it), and the Cholesky factors."""
    chol = jnp.linalg.cholesky(theta.Sigma)
    factorised = jnp.all(jnp.isfinite(chol), axis=(-2, -1))
    return jnp.where(factorised, log_index_weights(theta, O_t), -jnp.inf), chol


def sample_x_given_O(key, theta: Theta, O_t, n: int):
    """[n, D] positions drawn from p(x | O_t, Θ) ∝ p(O_t, x | Θ): the Gaussian mixture of eq. 23
    with weights :func:`log_index_weights` (where a robot that hears O_t may be). A component
    whose Σ_k float32 cannot factorise (an empty distribution's heavy-tailed prior draw) is
    left out: its factor is NaN, and one draw from it made a floor trial's whole cloud NaN."""
    k_index, k_normal = jax.random.split(key)
    # inverse CDF of the K weights shared by all n draws: n binary searches, where a Gumbel
    # draw per (draw, component) would cost n·K logarithms at every MCL step
    log_a, chol = _drawable_weights(theta, O_t)
    cdf = jnp.cumsum(jnp.exp(log_a - jnp.max(log_a)))
    t = jax.random.uniform(k_index, (n,), cdf.dtype) * cdf[-1]
    # kept below the total, so a component of weight 0 (a flat step of the CDF) is never drawn
    t = jnp.minimum(t, jnp.nextafter(cdf[-1], jnp.zeros_like(cdf[-1])))
    i = jnp.searchsorted(cdf, t, side="right")
    eps = jax.random.normal(k_normal, (n, theta.mu.shape[-1]), theta.mu.dtype)
    return theta.mu[i] + jnp.einsum("nij,nj->ni", chol[i], eps)


def log_p_x_given_O(theta: Theta, O_t, xy):
    """[M] log p(x_m | O_t, Θ): the density that :func:`sample_x_given_O` draws from, the
    mixture Σ_k a_k N(x | μ_k, Σ_k) / Σ_k a_k with a = :func:`log_index_weights` (what an
    importance weight of its draws divides by; without the components it cannot draw)."""
    log_a, _ = _drawable_weights(theta, O_t)
    return logsumexp(log_gaussian(theta, xy) + log_a, axis=-1) - logsumexp(log_a)


def log_concept_posterior(theta: Theta, xy):
    """[M, L] log p(C = l | x_m, Θ) ∝ π_l Σ_k φ_lk N(x_m | μ_k, Σ_k)."""
    a = log_position_given_concept(theta, xy) + theta.log_pi
    return a - logsumexp(a, axis=-1, keepdims=True)


def log_word_given_x(theta: Theta, xy):
    """[M, V] log p(w | x_m, Θ) = log Σ_l W_lw p(C = l | x_m, Θ) (§IV-D); under the switch
    model of the concept words W_l, the background words being what every place says."""
    return logsumexp(log_concept_posterior(theta, xy)[:, :, None] + theta.log_W[None], axis=1)


def best_word(theta: Theta, xy):
    """[M] argmax_w p(w | x_m, Θ): the place name the model would say at each position."""
    return jnp.argmax(log_word_given_x(theta, xy), axis=-1)


def log_likelihood(theta: Theta, x, O):
    """Σ_t log p(x_t, O_t | Θ) over the teaching data, (C_t, i_t) summed out."""
    log_px_l = log_position_given_concept(theta, x) + theta.log_pi
    return jnp.sum(logsumexp(log_px_l + O @ token_log_W(theta).T, axis=-1))
