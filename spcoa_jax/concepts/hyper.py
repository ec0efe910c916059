"""Hyper-parameters h, the parameters Θ = {W, μ, Σ, φ, π}, the weak-limit priors and the
collapsed log joint p(x, O, C, i | h) that scores a chain (paper §III-A, eqs. 1–8).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.scipy.special import gammaln, logsumexp

from kernels.samplers import (
    bartlett_from,
    bartlett_shapes,
    inverse_wishart_from,
    log_gamma,
    normals,
    tiny_matmul,
    tiny_matvec,
)
from kernels.special import lgamma_positive


class Hyper(NamedTuple):
    """h = {α, γ, β0, m0, κ0, V0, ν0} and the weak-limit sizes L, K (paper §IV-A, in metres), and
    the background-switch word model's β_bg, a, b (read only under ``words="switch"`` and
    ``"templates"``) and its templates' G, η (``"templates"`` only).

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
    beta_bg: float = 0.5        # background word model W_0 ~ Dir(β_bg) (concepts/switch.py)
    lambda_a: float = 1.0       # λ ~ Beta(a, b): the share of concept words among the tokens
    lambda_b: float = 1.0
    G: int = 10                 # number of sentence templates (weak limit; words="templates")
    eta: float = 1.0            # template proportions ρ ~ Dir(η/G)


ABSENT_LOG_W = -1e30
"""log W of a padding word (not in the vocabulary): finite, so 0 · log W = 0 in O_t · log W_l."""


class Theta(NamedTuple):
    """Θ of one chain; the discrete distributions are kept in log space (φ with α/K = 0.03
    routinely holds entries below float32's smallest normal)."""

    log_W: jax.Array    # [L, V] log W_l, word distribution of concept l (eq. 3)
    mu: jax.Array       # [K, D] μ_k, mean of position distribution k (eq. 8)
    Sigma: jax.Array    # [K, D, D] Σ_k, covariance of position distribution k (eq. 7)
    log_phi: jax.Array  # [L, K] log φ_l, mixture of position distributions of concept l (eq. 5)
    log_pi: jax.Array   # [L] log π, concept proportions (eq. 1)
    log_W0: jax.Array | None = None      # [V] background words (switch model), else None
    log_lambda: jax.Array | None = None  # [] log λ, the share of concept words (switch model)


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


def log_dirichlet_multinomial(n, a, mask=None):
    """log ∫ Π_j p_j^{n_j} Dir(p | a) dp along the last axis (a broadcasts against n); with a
    boolean ``mask`` (broadcasting likewise) the Dirichlet is over the masked-in entries only."""
    a = jnp.broadcast_to(a, n.shape)
    terms = gammaln(a + n) - gammaln(a)
    if mask is not None:
        a = jnp.where(mask, a, 0.0)
        terms = jnp.where(mask, terms, 0.0)
    return (gammaln(a.sum(-1)) - gammaln(a.sum(-1) + n.sum(-1)) + jnp.sum(terms, axis=-1))


def log_concept_predictive(hyper: Hyper, n_l, n_lk, rows=None, n_lw=None, count=None,
                           tokens=None, V=None, word_power=1.0):
    """[L'] log p(C_t = l | C_{-t}, i, O_t) up to a constant, W, φ and π integrated out, from the
    candidates' counts without datum t: n_l data, n_lk of them at t's position distribution,
    rows [J, L'] of t's J words, n_lw word tokens; ``count`` [J] t's tokens of its words
    (``tokens`` their sum) over a vocabulary of V:

        (n_l + γ/L) · (n_lk + α/K) / (n_l + α) · DirMult(count | rows + β0)

    the word term raised to ``word_power`` and left out with ``rows=None``. One formula for the
    collapsed sampler's step, the switch model's (concept tokens) and split–merge's allocation
    between two groups (L' = 2)."""
    L, K = hyper.L, hyper.K
    logits = (jnp.log(n_l + hyper.gamma / L) + jnp.log(n_lk + hyper.alpha / K)
              - jnp.log(n_l + hyper.alpha))
    if rows is None:
        return logits
    a = jnp.maximum(rows, 0.0) + hyper.beta0
    A = jnp.maximum(n_lw, 0.0) + V * hyper.beta0
    cnt = count[:, None]
    return logits + word_power * (
        jnp.sum(lgamma_positive(a + cnt) - lgamma_positive(a), axis=0)
        + lgamma_positive(A) - lgamma_positive(A + tokens))


def log_niw_evidence(c: Counts, hyper: Hyper):
    """Σ_k log p(x_k | h) with (μ_k, Σ_k) integrated out; empty distributions contribute 0."""
    return jnp.sum(log_niw_evidence_per_k(c, hyper))


def log_niw_evidence_per_k(c: Counts, hyper: Hyper):
    """[K] log p(x_k | h) of each position distribution's data (only ``c``'s n_k, sx_k, sxx_k
    and centre are read): the online learner's predictive is the difference of two."""
    D = c.sx_k.shape[-1]
    _, kappa_n, V_n, nu_n = niw_posterior(c, hyper)
    V0 = jnp.asarray(hyper.V0, jnp.float32)
    j = jnp.arange(D, dtype=jnp.float32)
    per_k = (-0.5 * D * c.n_k * jnp.log(jnp.pi)
             + 0.5 * D * (jnp.log(hyper.kappa0) - jnp.log(kappa_n))
             + 0.5 * hyper.nu0 * jnp.linalg.slogdet(V0)[1]
             - 0.5 * nu_n * jnp.linalg.slogdet(V_n)[1]
             + jnp.sum(gammaln(0.5 * (nu_n[:, None] - j)) - gammaln(0.5 * (hyper.nu0 - j)), -1))
    return per_k


def concept_terms(n_l, n_lk, n_lv, hyper: Hyper, word_mask=None) -> dict:
    """The collapsed joint's factors that the concept indices touch, from their counts: γ (π's
    Dirichlet–multinomial), α (the φ_l's) and β0 (the W_l's)."""
    return {"gamma": log_dirichlet_multinomial(n_l, hyper.gamma / hyper.L),
            "alpha": jnp.sum(log_dirichlet_multinomial(n_lk, hyper.alpha / hyper.K)),
            "beta0": jnp.sum(log_dirichlet_multinomial(n_lv, hyper.beta0, word_mask))}


def factor_terms(c: Counts, hyper: Hyper, word_mask=None) -> dict:
    """The collapsed joint's factors, by the hyper-parameter each depends on: γ, α, β0
    (:func:`concept_terms`) and V0 (the positions' NIW evidence)."""
    return {**concept_terms(c.n_l, c.n_lk, c.n_lv, hyper, word_mask),
            "V0": log_niw_evidence(c, hyper)}


def log_joint_collapsed(x, O, C, i, hyper: Hyper, word_mask=None):
    """log p(x, O, C, i | h) with Θ integrated out: the score of a chain's state.

    π, φ_l, W_l are Dirichlet–multinomial and (μ_k, Σ_k) NIW–Gaussian; O's multinomial
    coefficients are left out (they do not depend on C or i). ``word_mask [V]`` marks the
    vocabulary when O's columns are padded (see :func:`~spcoa_jax.concepts.fit.fit`).
    """
    t = factor_terms(counts(x, O, C, i, hyper.L, hyper.K), hyper, word_mask)
    return t["gamma"] + t["alpha"] + t["beta0"] + t["V0"]


def sample_theta(key, c: Counts, hyper: Hyper, word_mask=None, draw_W: bool = True):
    """Θ ~ p(Θ | x, O, C, i): eqs. 15 (W), 17 (μ, Σ), 18 (π), 20 (φ) — exact draws of every
    block, with zero counts a draw from the prior. With ``word_mask [V]``, W_l ~ Dir(β0 + n_l)
    over the masked-in words only; the others get log W = ``ABSENT_LOG_W``.

    Returns (Θ, M) with M [K, D, D] the upper-triangular precision factors, Σ_k⁻¹ = M_k M_kᵀ,
    that eq. 12 of the next sweep evaluates the position densities with. Given C and i the
    blocks are independent, so all gamma variates of W, φ and π come from one call. With
    ``draw_W=False`` W is not drawn (Θ's log W is empty, [L, 0]): the collapsed sweep, which
    never reads W, skips its L·V gamma variates.
    """
    L, K = hyper.L, hyper.K
    V = c.n_lv.shape[-1] if draw_W else 0
    D = c.sx_k.shape[-1]
    m_n, kappa_n, V_n, nu_n = niw_posterior(c, hyper)
    k_gamma, k_normal = jax.random.split(key)
    # all gamma variates (W, φ, π, Bartlett's diagonal) from one call, all normals from another:
    # each sampler call is a separate piece of the compiled program, seconds of XLA's time
    shapes = jnp.concatenate(([(hyper.beta0 + c.n_lv).reshape(-1)] if draw_W else [])
                             + [(hyper.alpha / K + c.n_lk).reshape(-1), hyper.gamma / L + c.n_l,
                                bartlett_shapes(nu_n, D).reshape(-1)])
    g = log_gamma(k_gamma, shapes)
    log_W = g[:L * V].reshape(L, V)
    if draw_W and word_mask is None:
        log_W = log_W - logsumexp(log_W, axis=-1, keepdims=True)
    elif draw_W:  # normalised over the vocabulary only
        log_W = jnp.where(word_mask, log_W, -jnp.inf)
        log_W = jnp.where(word_mask, log_W - logsumexp(log_W, axis=-1, keepdims=True),
                          ABSENT_LOG_W)
    log_phi = g[L * V:L * (V + K)].reshape(L, K)
    log_pi = g[L * (V + K):L * (V + K + 1)]
    z = normals(k_normal, (K * D * (D + 1),))
    A = bartlett_from(g[L * (V + K + 1):].reshape(K, D), z[:K * D * D].reshape(K, D, D))
    M, M_inv = inverse_wishart_from(A, V_n)
    # Σ = M⁻ᵀ M⁻¹, and μ ~ N(m_n, Σ/κ_n) is m_n + M⁻ᵀ z / √κ_n
    M_inv_T = jnp.swapaxes(M_inv, -1, -2)
    Sigma = tiny_matmul(M_inv_T, M_inv)
    mu = m_n + tiny_matvec(M_inv_T, z[K * D * D:].reshape(K, D)) / jnp.sqrt(kappa_n)[:, None]
    theta = Theta(log_W=log_W, mu=mu, Sigma=Sigma,
                  log_phi=log_phi - logsumexp(log_phi, axis=-1, keepdims=True),
                  log_pi=log_pi - logsumexp(log_pi))
    return theta, M


def sample_prior(key, hyper: Hyper, V: int, D: int = 2) -> Theta:
    """Θ ~ p(Θ | h): the weak-limit priors π ~ Dir(γ/L), φ_l ~ Dir(α/K), W_l ~ Dir(β0), NIW."""
    L, K = hyper.L, hyper.K
    zero = Counts(n_l=jnp.zeros(L), n_lk=jnp.zeros((L, K)), n_lv=jnp.zeros((L, V)),
                  n_k=jnp.zeros(K), sx_k=jnp.zeros((K, D)), sxx_k=jnp.zeros((K, D, D)),
                  centre=jnp.zeros(D))
    return sample_theta(key, zero, hyper)[0]
