"""Exact samplers that are fast on CPU: gamma and Dirichlet (in log space), categorical by
inverse CDF, inverse-Wishart by the Bartlett decomposition.

``jax.random.gamma`` spends most of its time in a per-element rejection loop; here one
Marsaglia–Tsang proposal is made for every element, and only the few rejected elements are
gathered into a small buffer and redrawn until accepted, so the cost stays close to one normal
and one uniform per draw while every draw is exact.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

_MIN_BUFFER = 32


def uniforms(key, shape):
    """U(0, 1) float32 draws on the midpoints of 2^23 equal bins: never 0 or 1, so logs and
    the inverse normal CDF stay finite."""
    bits = jax.random.bits(key, shape, jnp.uint32)
    return ((bits >> 9).astype(jnp.float32) + 0.5) * (1.0 / (1 << 23))


def normals(key, shape):
    """N(0, 1) float32 draws by inverse CDF of :func:`uniforms`."""
    u = uniforms(key, shape)
    return jnp.sqrt(2.0) * jax.scipy.special.erfinv(2.0 * u - 1.0)


def _marsaglia_tsang(key, b):
    """One Marsaglia–Tsang proposal for Gamma(b), b >= 1: (log value, accepted)."""
    d = b - 1.0 / 3.0
    c = jax.lax.rsqrt(9.0 * d)
    xu = uniforms(key, (2,) + b.shape)
    x = jnp.sqrt(2.0) * jax.scipy.special.erfinv(2.0 * xu[0] - 1.0)
    cx = 1.0 + c * x
    v = cx * cx * cx
    safe_v = jnp.where(v > 0, v, 1.0)
    log_v = jnp.log(safe_v)
    log_u = jnp.log(xu[1])
    ok = (v > 0) & (log_u < 0.5 * x * x + d - d * safe_v + d * log_v)
    return jnp.log(d) + log_v, ok


def _first_indices(mask, size: int):
    """Indices of the first ``size`` True entries of a 1-D mask, padded with len(mask).

    Like ``jnp.nonzero(mask, size=...)``, but the running count is an associative scan, which
    XLA on CPU runs several times faster than the cumulative sum inside ``nonzero``.
    """
    n = mask.shape[0]
    slot = jax.lax.associative_scan(jnp.add, mask.astype(jnp.int32)) - 1
    slot = jnp.where(mask, slot, size)
    return jnp.full((size,), n, jnp.int32).at[slot].set(jnp.arange(n, dtype=jnp.int32), mode="drop")


def log_gamma(key, a):
    """log G with G ~ Gamma(a, 1), elementwise over the array ``a`` (a > 0).

    Shapes a < 1 are drawn as Gamma(a + 1) * U^(1/a) (Marsaglia–Tsang's boost); the result is
    returned in log space because for a ~ 0.01 the draw itself underflows float32.
    """
    a = jnp.asarray(a, jnp.float32)
    shape = a.shape
    a = a.reshape(-1)
    n = a.shape[0]
    small = a < 1.0
    b = jnp.where(small, a + 1.0, a)
    k_first, k_boost, k_retry = jax.random.split(key, 3)
    value, ok = _marsaglia_tsang(k_first, b)
    cap = min(n, max(_MIN_BUFFER, n // 16))

    def redraw_pending(state):
        value, ok, round_ = state
        # Rejected elements (rarely more than a few percent) are redrawn through a small
        # buffer; more than fit in it only costs more rounds, never correctness.
        idx = _first_indices(~ok, cap)
        new_value, new_ok = _marsaglia_tsang(jax.random.fold_in(k_retry, round_),
                                             jnp.take(b, idx, mode="fill", fill_value=1.0))
        keep = jnp.where(new_ok, idx, n)
        return (value.at[keep].set(new_value, mode="drop"), ok.at[keep].set(True, mode="drop"),
                round_ + 1)

    value, _, _ = jax.lax.while_loop(lambda s: ~jnp.all(s[1]), redraw_pending,
                                     (value, ok, jnp.int32(0)))
    value = jnp.where(small, value + jnp.log(uniforms(k_boost, a.shape)) / a, value)
    return value.reshape(shape)


def gamma(key, a):
    """G ~ Gamma(a, 1) elementwise (exp of :func:`log_gamma`; underflows to 0 for tiny a)."""
    return jnp.exp(log_gamma(key, a))


def log_dirichlet(key, alpha):
    """log p with p ~ Dir(alpha) along the last axis; every row of ``alpha`` is one draw."""
    g = log_gamma(key, alpha)
    return g - jax.scipy.special.logsumexp(g, axis=-1, keepdims=True)


def dirichlet(key, alpha):
    """p ~ Dir(alpha) along the last axis."""
    return jnp.exp(log_dirichlet(key, alpha))


def categorical(key, logits):
    """One index per row of ``logits`` (unnormalised log-probabilities, last axis) by inverse CDF.

    A single uniform per row; the threshold is kept strictly below the total so that an
    outcome of zero probability is never drawn, even when the float32 sum rounds.
    """
    logits = jnp.asarray(logits, jnp.float32)
    p = jnp.exp(logits - jnp.max(logits, axis=-1, keepdims=True))
    cdf = jnp.cumsum(p, axis=-1)
    total = cdf[..., -1:]
    u = 1.0 - uniforms(key, total.shape)
    t = jnp.minimum(u * total, jnp.nextafter(total, 0.0))
    return jnp.sum(cdf <= t, axis=-1).astype(jnp.int32)


def bartlett_factor(key, nu, dim: int):
    """Lower-triangular A with A Aᵀ ~ Wishart(nu, I_dim): diag sqrt(chi²(nu - j)), normals below."""
    k_diag, k_off = jax.random.split(key)
    nu = jnp.asarray(nu, jnp.float32)
    half_dof = 0.5 * (nu[..., None] - jnp.arange(dim, dtype=jnp.float32))
    diag = jnp.exp(0.5 * (jnp.log(2.0) + log_gamma(k_diag, half_dof)))
    off = jnp.tril(normals(k_off, nu.shape + (dim, dim)), -1)
    return off + diag[..., :, None] * jnp.eye(dim)


def inverse_wishart_precision_factor(key, nu, Psi):
    """M with Σ = (M Mᵀ)⁻¹ ~ IW(nu, Psi), batched over leading axes; requires nu > dim - 1.

    With Psi = R Rᵀ and Bartlett A, Σ⁻¹ = R⁻ᵀ A Aᵀ R⁻¹ ~ Wishart(nu, Psi⁻¹), so M = R⁻ᵀ A.
    Returned instead of Σ because a Gaussian log-density needs only M (Mahalanobis ‖Mᵀ(x-μ)‖²,
    log det Σ = -2 log|det M|), and μ ~ N(m, Σ/κ) is m + M⁻ᵀ z / √κ.
    """
    dim = Psi.shape[-1]
    A = bartlett_factor(key, nu, dim)
    R = jnp.linalg.cholesky(Psi)
    return jax.scipy.linalg.solve_triangular(jnp.swapaxes(R, -1, -2), A, lower=False)


def inverse_wishart(key, nu, Psi):
    """Σ ~ IW(nu, Psi) (density ∝ |Σ|^-(nu+d+1)/2 exp(-tr(Psi Σ⁻¹)/2)), batched over leading axes."""
    M = inverse_wishart_precision_factor(key, nu, Psi)
    Minv = jnp.linalg.inv(M)
    return jnp.swapaxes(Minv, -1, -2) @ Minv
