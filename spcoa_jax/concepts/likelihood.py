"""Using Θ: position log-densities, p(O_t | x_t, Θ) for a batch of positions (eq. 23), the best
word for a position, and the log-likelihood of the teaching data under Θ.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.scipy.special import logsumexp

from spcoa_jax.concepts.hyper import Theta


def log_gaussian(theta: Theta, xy):
    """[M, K] log N(x_m | μ_k, Σ_k) for positions xy [M, D]."""
    D = xy.shape[-1]
    chol = jnp.linalg.cholesky(theta.Sigma)
    # whiten with the K small inverse factors once, then one batched product over the M points
    # (a triangular solve per point is what made concept-aided MCL slow)
    inv = jax.scipy.linalg.solve_triangular(chol, jnp.broadcast_to(jnp.eye(D), chol.shape), lower=True)
    white = jnp.einsum("kij,mkj->mki", inv, xy[:, None, :] - theta.mu[None, :, :])  # [M, K, D]
    maha = jnp.sum(white * white, axis=-1)                                          # [M, K]
    log_det = 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol, axis1=-2, axis2=-1)), axis=-1)
    return -0.5 * (maha + log_det[None, :] + D * jnp.log(2.0 * jnp.pi))


def log_position_given_concept(theta: Theta, xy):
    """[M, L] log p(x_m | C = l, Θ) = log Σ_k φ_lk N(x_m | μ_k, Σ_k) (inner sum of eq. 23)."""
    return logsumexp(log_gaussian(theta, xy)[:, None, :] + theta.log_phi[None, :, :], axis=-1)


def log_p_O_given_x(theta: Theta, O_t, xy, conditional: bool = False):
    """[M] log p(O_t | x_m, Θ) of eq. 23 for one bag of words O_t [V] and positions xy [M, D].

    As in the paper, Σ_l p(O_t | W_l) Σ_k p(x | μ_k, Σ_k) φ_lk π_l, which is p(O_t, x | Θ) and
    so also favours positions near any learned place; ``conditional=True`` divides by p(x | Θ)
    to give the proper conditional. The multinomial coefficient of O_t (constant in x) is omitted.
    The sums are swapped, Σ_k N(x | μ_k, Σ_k) Σ_l φ_lk π_l p(O_t | W_l), so the concept sum is
    done once per utterance, not per particle (MCL calls this for M particles every step).
    """
    per_concept = theta.log_phi + theta.log_pi[:, None]                       # [L, K]
    log_n = log_gaussian(theta, xy)                                            # [M, K]
    joint = logsumexp(log_n + logsumexp(per_concept + (theta.log_W @ O_t)[:, None], axis=0), -1)
    if conditional:
        joint = joint - logsumexp(log_n + logsumexp(per_concept, axis=0), axis=-1)
    return joint


def log_concept_posterior(theta: Theta, xy):
    """[M, L] log p(C = l | x_m, Θ) ∝ π_l Σ_k φ_lk N(x_m | μ_k, Σ_k)."""
    a = log_position_given_concept(theta, xy) + theta.log_pi
    return a - logsumexp(a, axis=-1, keepdims=True)


def log_word_given_x(theta: Theta, xy):
    """[M, V] log p(w | x_m, Θ) = log Σ_l W_lw p(C = l | x_m, Θ) (§IV-D)."""
    return logsumexp(log_concept_posterior(theta, xy)[:, :, None] + theta.log_W[None], axis=1)


def best_word(theta: Theta, xy):
    """[M] argmax_w p(w | x_m, Θ): the place name the model would say at each position."""
    return jnp.argmax(log_word_given_x(theta, xy), axis=-1)


def log_likelihood(theta: Theta, x, O):
    """Σ_t log p(x_t, O_t | Θ) over the teaching data, (C_t, i_t) summed out."""
    log_px_l = log_position_given_concept(theta, x) + theta.log_pi
    return jnp.sum(logsumexp(log_px_l + O @ theta.log_W.T, axis=-1))
