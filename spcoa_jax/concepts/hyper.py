"""Hyper-parameters h, the parameters Θ = {W, μ, Σ, φ, π}, the weak-limit priors and the
collapsed log joint p(x, O, C, i | h) that scores a chain (paper §III-A, eqs. 1–8).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.scipy.special import gammaln, logsumexp

from kernels.samplers import inverse_wishart_precision_factor, log_gamma, normals


class Hyper(NamedTuple):
    """h = {α, γ, β0, m0, κ0, V0, ν0} and the weak-limit sizes L, K (paper §IV-A, in metres).

    Plain Python numbers and tuples, so a Hyper is hashable and can be a static argument.
    """

    L: int = 50                 # number of spatial concepts (weak limit of π ~ GEM(γ))
    K: int = 50                 # number of position distributions (weak limit of φ_l ~ GEM(α))
    alpha: float = 1.5          # φ_l ~ Dir(α/K)  (eq. 5)
    gamma: float = 8.0          # π ~ Dir(γ/L)    (eq. 1)
    beta0: float = 0.5          # W_l ~ Dir(β0)   (eq. 3)
    m0: tuple = (0.0, 0.0)      # NIW prior mean of μ_k (eq. 8), metres
    kappa0: float = 0.001       # NIW prior strength of μ_k (eq. 8)
    V0: tuple = ((0.1, 0.0), (0.0, 0.1))  # NIW scale of Σ_k (eq. 7): the paper's 1000 cm² in m²
    nu0: float = 2.0            # NIW degrees of freedom of Σ_k (eq. 7)


class Theta(NamedTuple):
    """Θ of one chain; the discrete distributions are kept in log space (φ with α/K = 0.03
    routinely holds entries below float32's smallest normal)."""

    log_W: jax.Array    # [L, V] log W_l, word distribution of concept l (eq. 3)
    mu: jax.Array       # [K, D] μ_k, mean of position distribution k (eq. 8)
    Sigma: jax.Array    # [K, D, D] Σ_k, covariance of position distribution k (eq. 7)
    log_phi: jax.Array  # [L, K] log φ_l, mixture of position distributions of concept l (eq. 5)
    log_pi: jax.Array   # [L] log π, concept proportions (eq. 1)


class Counts(NamedTuple):
    """Sufficient statistics of (x, O) given the indices C, i."""

    n_l: jax.Array    # [L] data per concept
    n_lk: jax.Array   # [L, K] data per (concept, position distribution)
    n_lv: jax.Array   # [L, V] word counts per concept
    n_k: jax.Array    # [K] data per position distribution
    sx_k: jax.Array   # [K, D] sum of (x - centre) per position distribution
    sxx_k: jax.Array  # [K, D, D] sum of (x - centre)(x - centre)ᵀ
    centre: jax.Array  # [D] the data mean, subtracted for float32 accuracy of the scatter


def counts(x, O, C, i, L: int, K: int) -> Counts:
    """Counts of the data under the assignments C [N], i [N] (positions x [N, D], words O [N, V])."""
    oc = jax.nn.one_hot(C, L, dtype=jnp.float32)
    oi = jax.nn.one_hot(i, K, dtype=jnp.float32)
    centre = jnp.mean(x, axis=0)
    xc = x - centre
    return Counts(n_l=oc.sum(0), n_lk=oc.T @ oi, n_lv=oc.T @ O, n_k=oi.sum(0), sx_k=oi.T @ xc,
                  sxx_k=jnp.einsum("nk,nd,ne->kde", oi, xc, xc), centre=centre)


def niw_posterior(c: Counts, hyper: Hyper):
    """(m_n, κ_n, V_n, ν_n) of each position distribution (eq. 17), in the data's frame."""
    m0 = jnp.asarray(hyper.m0, jnp.float32) - c.centre
    V0 = jnp.asarray(hyper.V0, jnp.float32)
    n = c.n_k
    kappa_n = hyper.kappa0 + n
    nu_n = hyper.nu0 + n
    m_n = (hyper.kappa0 * m0 + c.sx_k) / kappa_n[:, None]
    # V_n = V0 + Σ x xᵀ + κ0 m0 m0ᵀ - κ_n m_n m_nᵀ, written as scatter about the cluster mean
    # plus the shrinkage term so that no large terms cancel in float32.
    safe_n = jnp.maximum(n, 1.0)
    xbar = c.sx_k / safe_n[:, None]
    scatter = c.sxx_k - n[:, None, None] * xbar[:, :, None] * xbar[:, None, :]
    diff = xbar - m0
    shrink = (hyper.kappa0 * n / kappa_n)[:, None, None] * diff[:, :, None] * diff[:, None, :]
    V_n = V0 + scatter + shrink
    return m_n + c.centre, kappa_n, 0.5 * (V_n + jnp.swapaxes(V_n, -1, -2)), nu_n


def _log_dirichlet_multinomial(n, a):
    """log ∫ Π_j p_j^{n_j} Dir(p | a) dp along the last axis (a broadcasts against n)."""
    a = jnp.broadcast_to(a, n.shape)
    return (gammaln(a.sum(-1)) - gammaln(a.sum(-1) + n.sum(-1))
            + jnp.sum(gammaln(a + n) - gammaln(a), axis=-1))


def _log_niw_evidence(c: Counts, hyper: Hyper):
    """Σ_k log p(x_k | h) with (μ_k, Σ_k) integrated out; empty distributions contribute 0."""
    D = c.sx_k.shape[-1]
    _, kappa_n, V_n, nu_n = niw_posterior(c, hyper)
    V0 = jnp.asarray(hyper.V0, jnp.float32)
    j = jnp.arange(D, dtype=jnp.float32)
    per_k = (-0.5 * D * c.n_k * jnp.log(jnp.pi)
             + 0.5 * D * (jnp.log(hyper.kappa0) - jnp.log(kappa_n))
             + 0.5 * hyper.nu0 * jnp.linalg.slogdet(V0)[1]
             - 0.5 * nu_n * jnp.linalg.slogdet(V_n)[1]
             + jnp.sum(gammaln(0.5 * (nu_n[:, None] - j)) - gammaln(0.5 * (hyper.nu0 - j)), -1))
    return jnp.sum(per_k)


def log_joint_collapsed(x, O, C, i, hyper: Hyper):
    """log p(x, O, C, i | h) with Θ integrated out: the score of a chain's state.

    π, φ_l, W_l are Dirichlet–multinomial and (μ_k, Σ_k) NIW–Gaussian; O's multinomial
    coefficients are left out (they do not depend on C or i).
    """
    c = counts(x, O, C, i, hyper.L, hyper.K)
    return (_log_dirichlet_multinomial(c.n_l, hyper.gamma / hyper.L)
            + jnp.sum(_log_dirichlet_multinomial(c.n_lk, hyper.alpha / hyper.K))
            + jnp.sum(_log_dirichlet_multinomial(c.n_lv, hyper.beta0))
            + _log_niw_evidence(c, hyper))


_ROWS = 8  # concepts whose W_l and φ_l are drawn together in one block


def _draw_rows(key, log_W, log_phi, shape_W, shape_phi, fresh):
    """log_W, log_phi with the rows l where ``fresh[l]`` replaced by log Dir(shape_W[l]) and
    log Dir(shape_phi[l]) draws; the other rows are kept.

    The fresh rows are drawn _ROWS at a time in a loop that stops after the last of them, so the
    cost follows the number of fresh concepts, not L.
    """
    L, V = shape_W.shape
    R = min(L, _ROWS)
    shapes = jnp.concatenate([shape_W, shape_phi], axis=1)
    order = jnp.argsort(~fresh, stable=True)
    count = jnp.sum(fresh)

    def block(state):
        j, lw, lp = state
        pos = j * R + jnp.arange(R)
        rows = jnp.where(pos < count, order[jnp.minimum(pos, L - 1)], L)
        g = log_gamma(jax.random.fold_in(key, j),
                      jnp.take(shapes, rows, axis=0, mode="fill", fill_value=1.0))
        g_W, g_phi = g[:, :V], g[:, V:]
        lw = lw.at[rows].set(g_W - logsumexp(g_W, axis=-1, keepdims=True), mode="drop")
        lp = lp.at[rows].set(g_phi - logsumexp(g_phi, axis=-1, keepdims=True), mode="drop")
        return j + 1, lw, lp

    _, log_W, log_phi = jax.lax.while_loop(lambda s: s[0] * R < count, block,
                                           (jnp.int32(0), log_W, log_phi))
    return log_W, log_phi


def sample_theta(key, c: Counts, hyper: Hyper, previous: Theta | None = None,
                 fresh=None) -> Theta:
    """Θ ~ p(Θ | x, O, C, i): eqs. 15 (W), 17 (μ, Σ), 18 (π), 20 (φ) — exact draws.

    Given C and i the blocks are independent. With ``previous`` and a mask ``fresh`` [L], only
    the concepts l with ``fresh[l]`` get new W_l and φ_l; the others keep ``previous``'s. That
    is still a Gibbs update (of a block chosen from C, not from Θ) as long as every concept
    holding data is fresh: an empty concept's W_l and φ_l are independent of everything else,
    so leaving them alone for a sweep keeps the posterior invariant. With zero counts and no
    ``previous`` this is a draw from the prior.
    """
    L, K = hyper.L, hyper.K
    V = c.n_lv.shape[-1]
    D = c.sx_k.shape[-1]
    m_n, kappa_n, V_n, nu_n = niw_posterior(c, hyper)
    k_rows, k_pi, k_iw, k_mu = jax.random.split(key, 4)
    if previous is None:
        previous = Theta(jnp.zeros((L, V)), None, None, jnp.zeros((L, K)), None)
        fresh = jnp.ones(L, bool)
    log_W, log_phi = _draw_rows(k_rows, previous.log_W, previous.log_phi, hyper.beta0 + c.n_lv,
                                hyper.alpha / K + c.n_lk, fresh)
    log_pi = log_gamma(k_pi, hyper.gamma / L + c.n_l)
    M = inverse_wishart_precision_factor(k_iw, nu_n, V_n)
    Minv = jnp.linalg.inv(M)
    Sigma = jnp.swapaxes(Minv, -1, -2) @ Minv
    z = normals(k_mu, (K, D))
    mu = m_n + jnp.einsum("kdj,kd->kj", Minv, z) / jnp.sqrt(kappa_n)[:, None]
    return Theta(log_W=log_W, mu=mu, Sigma=Sigma, log_phi=log_phi,
                 log_pi=log_pi - logsumexp(log_pi))


def sample_prior(key, hyper: Hyper, V: int, D: int = 2) -> Theta:
    """Θ ~ p(Θ | h): the weak-limit priors π ~ Dir(γ/L), φ_l ~ Dir(α/K), W_l ~ Dir(β0), NIW."""
    L, K = hyper.L, hyper.K
    zero = Counts(n_l=jnp.zeros(L), n_lk=jnp.zeros((L, K)), n_lv=jnp.zeros((L, V)),
                  n_k=jnp.zeros(K), sx_k=jnp.zeros((K, D)), sxx_k=jnp.zeros((K, D, D)),
                  centre=jnp.zeros(D))
    return sample_theta(key, zero, hyper)
