"""The blocked Gibbs sweep of Algorithm 1 over one chain: i_t (eq. 12), C_t (eq. 13), then
Θ = {W, μ, Σ, π, φ} from its conditional (eqs. 15, 17, 18, 20), and optionally x_t (eq. 21).
Batching over chains is the caller's ``vmap``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from kernels.samplers import categorical, gaussian_information, tiny_matmul, tiny_matvec
from spcoa_jax.concepts.hyper import Hyper, Theta, counts, sample_theta


class GibbsState(NamedTuple):
    """One chain's state: the indices, the parameters they were drawn with, and the positions."""

    C: jax.Array          # [N] concept index C_t of each teaching datum (eq. 2)
    i: jax.Array          # [N] position-distribution index i_t (eq. 6)
    theta: Theta
    x: jax.Array          # [N, D] positions x_t: the teaching positions, or eq. 21's last draw
    precision: jax.Array  # [K, D, D] upper-triangular M_k, Σ_k⁻¹ = M_k M_kᵀ, drawn with theta


def log_gaussian_precision(mu, M, x):
    """[N, K] log N(x_t | μ_k, Σ_k) with Σ_k⁻¹ = M_k M_kᵀ (M_k upper triangular): eq. 12's
    densities without factorising Σ_k again. Unrolled over the tiny D (see
    :func:`~kernels.samplers.tiny_matmul`), so XLA fuses it into one elementwise loop."""
    D = x.shape[-1]
    diff = [x[:, None, d] - mu[None, :, d] for d in range(D)]               # D × [N, K]
    maha = 0.0
    for e in range(D):
        white = sum(M[None, :, d, e] * diff[d] for d in range(e + 1))       # (Mᵀ (x - μ))_e
        maha = maha + white * white
    log_det = sum(jnp.log(M[:, d, d]) for d in range(D))                   # ½ log det Σ⁻¹
    return -0.5 * maha + log_det[None, :] - 0.5 * D * jnp.log(2.0 * jnp.pi)


def _theta_given_indices(key, x, O, C, i, hyper: Hyper, word_power, word_mask):
    c = counts(x, O, C, i, hyper.L, hyper.K)
    return sample_theta(key, c._replace(n_lv=word_power * c.n_lv), hyper, word_mask)


def resample_positions(key, x_hat, i, mu, M, x_sd: float):
    """x_t ~ N(x_t | x̂_t, x_sd² I) N(x_t | μ_{i_t}, Σ_{i_t}) (normalised): eq. 21 with the
    motion and sensor terms p(x_{t+1} | x_t, u) p(z_t | x_t) p(x_t | x_{t-1}, u) replaced by a
    Gaussian of the localization error around the teaching position x̂_t, the only trace of
    them the sweep has. The product of two Gaussians is drawn exactly in information form."""
    D = x_hat.shape[-1]
    P_i = tiny_matmul(M, jnp.swapaxes(M, -1, -2))[i]                       # Σ_{i_t}⁻¹ [N, D, D]
    h = x_hat / x_sd ** 2 + tiny_matvec(P_i, mu[i])
    return gaussian_information(key, P_i + jnp.eye(D) / x_sd ** 2, h)


def init_state(key, x, O, hyper: Hyper, word_mask=None) -> GibbsState:
    """A random start: C_t, i_t uniform over L and K, then Θ drawn from its conditional
    (``word_mask [V]``: the vocabulary, when O's columns are padded)."""
    k_C, k_i, k_theta = jax.random.split(key, 3)
    N = x.shape[0]
    C = jax.random.randint(k_C, (N,), 0, hyper.L, dtype=jnp.int32)
    i = jax.random.randint(k_i, (N,), 0, hyper.K, dtype=jnp.int32)
    theta, M = _theta_given_indices(k_theta, x, O, C, i, hyper, 1.0, word_mask)
    return GibbsState(C, i, theta, x, M)


def sweep(key, state: GibbsState, x, O, hyper: Hyper, word_power=1.0, resample_x: bool = False,
          x_sd: float = 0.1, word_mask=None) -> GibbsState:
    """One sweep in the paper's order; ``word_power`` < 1 tempers the words' likelihood
    (used only while annealing; 1 is the paper's sampler). With ``resample_x`` the positions
    are redrawn last (eq. 21, see :func:`resample_positions`) around the teaching positions x."""
    k_i, k_C, k_theta, k_x = jax.random.split(key, 4)
    theta = state.theta
    # eq. 12: i_t ∝ N(x_t | μ_k, Σ_k) φ_{C_t, k}
    i = categorical(k_i, log_gaussian_precision(theta.mu, state.precision, state.x)
                    + theta.log_phi[state.C])
    # eq. 13: C_t ∝ Mult(O_t | W_l) φ_{l, i_t} π_l
    C = categorical(k_C, word_power * (O @ theta.log_W.T) + theta.log_phi[:, i].T + theta.log_pi)
    theta, M = _theta_given_indices(k_theta, state.x, O, C, i, hyper, word_power, word_mask)
    positions = (resample_positions(k_x, x, i, theta.mu, M, x_sd) if resample_x else state.x)
    return GibbsState(C, i, theta, positions, M)


def run_chain(key, x, O, hyper: Hyper, iterations: int, anneal: int = 0,
              resample_x: bool = False, x_sd: float = 0.1, word_mask=None) -> GibbsState:
    """A random start followed by ``iterations`` sweeps; the first ``anneal`` of them raise the
    words' likelihood to a power rising linearly to 1, so the early sweeps organise the
    concepts around positions before the phrase words can lock them in."""
    k_init, k_run = jax.random.split(key)
    state = init_state(k_init, x, O, hyper, word_mask)
    power = jnp.minimum(1.0, (jnp.arange(iterations, dtype=jnp.float32) + 1.0) / max(anneal, 1))

    def _step(s, j):
        return sweep(jax.random.fold_in(k_run, j), s, x, O, hyper, power[j], resample_x,
                     x_sd, word_mask), None

    state, _ = jax.lax.scan(_step, state, jnp.arange(iterations))
    return state
