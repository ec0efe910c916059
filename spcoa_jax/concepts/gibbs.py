"""The blocked Gibbs sweep of Algorithm 1 over one chain: i_t (eq. 12), C_t (eq. 13), then
Θ = {W, μ, Σ, π, φ} from its conditional (eqs. 15, 17, 18, 20). Batching over chains is the
caller's ``vmap``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from kernels.samplers import categorical
from spcoa_jax.concepts.hyper import Hyper, Theta, counts, sample_theta
from spcoa_jax.concepts.likelihood import log_gaussian


class GibbsState(NamedTuple):
    """One chain's state: the indices and the parameters they were drawn with."""

    C: jax.Array      # [N] concept index C_t of each teaching datum (eq. 2)
    i: jax.Array      # [N] position-distribution index i_t (eq. 6)
    theta: Theta


_REFRESH = 4  # empty concepts whose W_l, φ_l are redrawn from the prior each sweep


def _theta_given_indices(key, x, O, C, i, hyper: Hyper, word_power, previous=None):
    """Θ | C, i. With ``previous``, the concepts holding data and ``_REFRESH`` empty ones in
    a random window are drawn afresh; the other empty ones keep their W_l, φ_l (see
    ``sample_theta``), which spares most of the L·V gamma draws of eq. 15 once few concepts
    are in use, and still redraws every empty concept every L/_REFRESH sweeps on average."""
    c = counts(x, O, C, i, hyper.L, hyper.K)
    c = c._replace(n_lv=word_power * c.n_lv)
    if previous is None:
        return sample_theta(key, c, hyper)
    k_window, k_theta = jax.random.split(key)
    start = jax.random.randint(k_window, (), 0, hyper.L)
    window = (jnp.arange(hyper.L) - start) % hyper.L < _REFRESH
    return sample_theta(k_theta, c, hyper, previous, (c.n_l > 0) | window)


def init_state(key, x, O, hyper: Hyper) -> GibbsState:
    """A random start: C_t, i_t uniform over L and K, then Θ drawn from its conditional."""
    k_C, k_i, k_theta = jax.random.split(key, 3)
    N = x.shape[0]
    C = jax.random.randint(k_C, (N,), 0, hyper.L, dtype=jnp.int32)
    i = jax.random.randint(k_i, (N,), 0, hyper.K, dtype=jnp.int32)
    return GibbsState(C, i, _theta_given_indices(k_theta, x, O, C, i, hyper, 1.0))


def sweep(key, state: GibbsState, x, O, hyper: Hyper, word_power=1.0) -> GibbsState:
    """One sweep in the paper's order; ``word_power`` < 1 tempers the words' likelihood
    (used only while annealing; 1 is the paper's sampler)."""
    k_i, k_C, k_theta = jax.random.split(key, 3)
    theta = state.theta
    # eq. 12: i_t ∝ N(x_t | μ_k, Σ_k) φ_{C_t, k}
    i = categorical(k_i, log_gaussian(theta, x) + theta.log_phi[state.C])
    # eq. 13: C_t ∝ Mult(O_t | W_l) φ_{l, i_t} π_l
    C = categorical(k_C, word_power * (O @ theta.log_W.T) + theta.log_phi[:, i].T + theta.log_pi)
    return GibbsState(C, i, _theta_given_indices(k_theta, x, O, C, i, hyper, word_power, theta))


def run_chain(key, x, O, hyper: Hyper, iterations: int, anneal: int = 0) -> GibbsState:
    """A random start followed by ``iterations`` sweeps; the first ``anneal`` of them raise the
    words' likelihood to a power rising linearly to 1, so the early sweeps organise the
    concepts around positions before the phrase words can lock them in."""
    k_init, k_run = jax.random.split(key)
    state = init_state(k_init, x, O, hyper)
    power = jnp.minimum(1.0, (jnp.arange(iterations, dtype=jnp.float32) + 1.0) / max(anneal, 1))

    def _step(s, j):
        return sweep(jax.random.fold_in(k_run, j), s, x, O, hyper, power[j]), None

    state, _ = jax.lax.scan(_step, state, jnp.arange(iterations))
    return state
