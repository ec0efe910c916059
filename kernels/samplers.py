"""Exact samplers that are fast on CPU: random words by Philox, gamma and Dirichlet (in log
space), categorical by inverse CDF, inverse-Wishart by the Bartlett decomposition.

Two costs dominate naive sampling on CPU. Threefry, JAX's default bit generator, costs tens of
nanoseconds per 32-bit word there, so bulk randomness comes from Philox-4x32-10 (Salmon et al.,
SC 2011; the generator of cuRAND and NumPy's ``Philox``), keyed once per call from the JAX key
and counting through the array: four words per hash, a few nanoseconds each. And
``jax.random.gamma`` runs a rejection loop per element until the slowest element of the batch
is accepted; here every element gets one Marsaglia–Tsang proposal, and the few rejected ones
share a shrinking number of fresh proposals (see :func:`log_gamma`), so a draw costs about
two proposals' time, not the slowest element's, while staying exact.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

_PHILOX_M = (np.uint32(0xD2511F53), np.uint32(0xCD9E8D57))  # round multipliers
_PHILOX_W = (np.uint32(0x9E3779B9), np.uint32(0xBB67AE85))  # Weyl key increments
_PHILOX_ROUNDS = 10


def _mulhilo(m: np.uint32, x):
    """(high, low) 32-bit halves of the 64-bit product m · x, in 16-bit pieces: ``lax.mulhi``
    does not pass JAX's sharded (SPMD) lowering, and 64-bit integers need x64 mode."""
    m_hi, m_lo = np.uint32(int(m) >> 16), np.uint32(int(m) & 0xFFFF)
    x_hi, x_lo = x >> 16, x & np.uint32(0xFFFF)
    lo_lo, hi_lo, lo_hi = m_lo * x_lo, m_hi * x_lo, m_lo * x_hi
    carry = ((lo_lo >> 16) + (hi_lo & np.uint32(0xFFFF)) + (lo_hi & np.uint32(0xFFFF))) >> 16
    return m_hi * x_hi + (hi_lo >> 16) + (lo_hi >> 16) + carry, m * x


def _philox(k0, k1, x0, x1, x2, x3):
    """Philox-4x32-10 of the counters (x0, x1, x2, x3) under the key (k0, k1): four words."""
    for r in range(_PHILOX_ROUNDS):
        if r:
            k0, k1 = k0 + _PHILOX_W[0], k1 + _PHILOX_W[1]
        hi0, lo0 = _mulhilo(_PHILOX_M[0], x0)
        hi1, lo1 = _mulhilo(_PHILOX_M[1], x2)
        x0, x1, x2, x3 = hi1 ^ x1 ^ k0, lo1, hi0 ^ x3 ^ k1, lo0
    return x0, x1, x2, x3


def random_words(key, shape):
    """Four independent arrays of uniform uint32 words of ``shape``, one Philox block per
    element. Callers take the words they need elementwise: stacking the four into one array
    stops XLA on CPU from fusing the hash, which then costs many times more."""
    k = jax.random.bits(key, (2,), jnp.uint32)
    c = lax.iota(jnp.uint32, max(math.prod(shape), 1))[: math.prod(shape)].reshape(shape)
    zero = jnp.zeros_like(c)
    return _philox(k[0], k[1], c, zero, zero, zero)


def _pooled_words(keys, sizes):
    """``random_words(keys[s], (sizes[s],))`` for every s, concatenated, from one Philox
    evaluation keyed per element: the same words as separate calls, with one copy of the
    unrolled hash in the program instead of one per call (each copy is ~400 operations to
    trace, lower and compile)."""
    k = jax.vmap(lambda key: jax.random.bits(key, (2,), jnp.uint32))(keys)      # [S, 2]
    k0, k1 = (jnp.concatenate([jnp.broadcast_to(k[s, j], (n,)) for s, n in enumerate(sizes)])
              for j in (0, 1))
    c = jnp.concatenate([lax.iota(jnp.uint32, n) for n in sizes])
    zero = jnp.zeros_like(c)
    # a barrier, or XLA fuses the hash into each consumer of a slice and repeats it there
    return lax.optimization_barrier(_philox(k0, k1, c, zero, zero, zero)[:3])


def _uniform(word):
    """U(0, 1) on the midpoints of 2^23 equal bins: never 0 or 1, so logs and the inverse
    normal CDF stay finite."""
    return ((word >> 9).astype(jnp.float32) + 0.5) * (1.0 / (1 << 23))


def _normal(word):
    return jnp.sqrt(2.0) * jax.scipy.special.erfinv(2.0 * _uniform(word) - 1.0)


def uniforms(key, shape):
    """U(0, 1) float32 draws (see :func:`_uniform`)."""
    return _uniform(random_words(key, tuple(shape))[0])


def gumbel_of(u):
    """Standard Gumbel variates −log(−log u) of U(0, 1) draws u: argmax(logits + gumbel) is a
    categorical draw (the sequential samplers' steps, one uniform block for a whole pass)."""
    return -jnp.log(-jnp.log(u))


def gumbels(key, shape):
    """Standard Gumbel float32 draws, :func:`gumbel_of` :func:`uniforms`."""
    return gumbel_of(uniforms(key, shape))


def normals(key, shape):
    """N(0, 1) float32 draws by inverse CDF of :func:`uniforms`."""
    return _normal(random_words(key, tuple(shape))[0])


def _proposal(a, w0, w1, w2):
    """One Marsaglia–Tsang proposal for log Gamma(a) from three random words: the log value,
    or +inf where it is rejected. Shapes a < 1 are proposed as Gamma(a + 1) * U^(1/a).

    One output, so that XLA fuses the hash, the inverse CDF and the test into one loop; with
    separate value and acceptance outputs it recomputes the hash for each.
    """
    small = a < 1.0
    d = jnp.where(small, a + 1.0, a) - 1.0 / 3.0
    x = _normal(w0)
    cx = 1.0 + lax.rsqrt(9.0 * d) * x
    v = cx * cx * cx
    safe_v = jnp.where(v > 0, v, 1.0)
    log_v = jnp.log(safe_v)
    ok = (v > 0) & (jnp.log(_uniform(w1)) < 0.5 * x * x + d - d * safe_v + d * log_v)
    boost = jnp.where(small, jnp.log(_uniform(w2)) / a, 0.0)
    return jnp.where(ok, jnp.log(d) + log_v + boost, jnp.inf)


# Retry rounds: round r gives one fresh proposal to every group of _GROUPS[r] elements, taken
# by the group's first pending element. The first proposal leaves at most ~5 % pending; the
# groups grow as the pending elements thin out, so the fresh proposals number a quarter of the
# first round's and the rounds rarely leave any element for the final loop. (Measured on CPU:
# the first proposal ~20 ns per element, all retries together ~10-20 ns, most of it memory
# passes over the array.)
_GROUPS = (8, 16, 32, 64, 128)


def _retry(words, a, value, group: int):
    """One retry round over the flat arrays (length a multiple of ``group``), with the
    round's random ``words`` (three arrays of length len(a) / group). Member s of group g is
    element s * G + g: the groups are strided so that finding each group's first pending
    member is a reduction over a leading axis. The proposals are scattered back rather than
    selected by broadcasting, which XLA would fuse by recomputing them for every member."""
    G = a.shape[0] // group
    member = jnp.arange(group, dtype=jnp.int32)[:, None]
    first = jnp.min(jnp.where(value.reshape(group, G) == jnp.inf, member, group), axis=0)
    idx = first * G + jnp.arange(G, dtype=jnp.int32)  # >= len(a) where nothing is pending
    new = _proposal(jnp.take(a, idx, mode="fill", fill_value=1.0), *words)
    return value.at[idx].set(new, mode="drop")


def log_gamma(key, a):
    """log G with G ~ Gamma(a, 1), elementwise over the array ``a`` (a > 0).

    In log space because for a ~ 0.01 the draw itself underflows float32. Every element's
    value is its first accepted proposal of a sequence of fresh, independent ones, whichever
    retry round supplies them, so the draw is exact; a ``while_loop`` runs retry rounds until
    no element is pending. The first proposal's and the fixed rounds' words come from one pooled
    Philox evaluation (:func:`_pooled_words`).
    """
    a = jnp.asarray(a, jnp.float32)
    shape = a.shape
    n = math.prod(shape)
    span = _GROUPS[-1]
    padded = -(-max(n, 1) // span) * span
    a = jnp.pad(a.reshape(-1), (0, padded - n), constant_values=1.0)
    k_first, k_retry = jax.random.split(key)
    rounds = jax.vmap(lambda r: jax.random.fold_in(k_retry, r))(jnp.arange(len(_GROUPS)))
    sizes = [padded] + [padded // group for group in _GROUPS]
    pool = _pooled_words(jnp.concatenate([k_first[None], rounds]), sizes)
    ends = np.cumsum([0] + sizes)
    value = _proposal(a, *(w[:padded] for w in pool))
    for r, group in enumerate(_GROUPS):
        value = _retry([w[ends[r + 1]:ends[r + 2]] for w in pool], a, value, group)

    def more(state):
        value, r = state
        words = random_words(jax.random.fold_in(k_retry, r), (padded // span,))
        return _retry(words[:3], a, value, span), r + 1

    value, _ = lax.while_loop(lambda s: jnp.any(s[0] == jnp.inf), more,
                              (value, jnp.int32(len(_GROUPS))))
    return value[:n].reshape(shape)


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


_UNROLL_CATEGORIES = 64  # up to this many outcomes the running sum is unrolled


def categorical(key, logits):
    """One index per row of ``logits`` (unnormalised log-probabilities, last axis) by inverse CDF.

    A single uniform per row; the index is the number of partial sums at or below u · total,
    with the threshold kept strictly below the total, so an outcome of zero probability (whose
    partial sum equals its predecessor's) is never drawn, even when the float32 sum rounds.
    For few outcomes the partial sums are an unrolled running sum: XLA on CPU runs
    ``cumsum`` along a short minor axis as a quadratic windowed reduction, several times slower.
    """
    logits = jnp.asarray(logits, jnp.float32)
    p = jnp.exp(logits - jnp.max(logits, axis=-1, keepdims=True))
    n = p.shape[-1]
    if n <= _UNROLL_CATEGORIES:
        cdf = [p[..., 0]]
        for j in range(1, n):
            cdf.append(cdf[-1] + p[..., j])
    else:
        cdf = list(jnp.moveaxis(jnp.cumsum(p, axis=-1), -1, 0))
    total = cdf[-1]
    u = 1.0 - uniforms(key, total.shape)
    t = jnp.minimum(u * total, jnp.nextafter(total, 0.0))
    return sum((c <= t).astype(jnp.int32) for c in cdf)


# Small-matrix algebra unrolled over the static dimension: elementwise over the batch axes, so
# XLA fuses it, where a LAPACK call per 2×2 matrix would cost more than the rest of a sweep.
# No broadcast-and-reduce over the tiny axes either: XLA CPU's YNNPACK fusion of jaxlib 0.10.2
# miscompiles -0.5 * sum(sum(d[..., :, None] * M, -2) ** 2, -1) (wrong values, no error).

def _stack_matrix(rows):
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def tiny_matmul(A, B):
    """A @ B for batches of tiny matrices [..., I, J] @ [..., J, K], unrolled over I, J, K."""
    I, J, K = A.shape[-2], A.shape[-1], B.shape[-1]
    return _stack_matrix([[sum(A[..., i, j] * B[..., j, k] for j in range(J)) for k in range(K)]
                          for i in range(I)])


def tiny_matvec(A, v):
    """A @ v for batches of tiny matrices A [..., I, J] and vectors v [..., J], unrolled."""
    I, J = A.shape[-2], A.shape[-1]
    return jnp.stack([sum(A[..., i, j] * v[..., j] for j in range(J)) for i in range(I)], axis=-1)


def _cholesky(A):
    """Lower-triangular R with A = R Rᵀ for symmetric positive-definite A [..., D, D]."""
    D = A.shape[-1]
    zero = jnp.zeros_like(A[..., 0, 0])
    R = [[zero] * D for _ in range(D)]
    for j in range(D):
        R[j][j] = jnp.sqrt(A[..., j, j] - sum(R[j][k] * R[j][k] for k in range(j)))
        for i in range(j + 1, D):
            R[i][j] = (A[..., i, j] - sum(R[i][k] * R[j][k] for k in range(j))) / R[j][j]
    return _stack_matrix(R)


def _lower_inverse(R):
    """R⁻¹ of lower-triangular R [..., D, D] by forward substitution."""
    D = R.shape[-1]
    zero = jnp.zeros_like(R[..., 0, 0])
    X = [[zero] * D for _ in range(D)]
    for i in range(D):
        X[i][i] = 1.0 / R[..., i, i]
        for j in range(i):
            X[i][j] = -sum(R[..., i, k] * X[k][j] for k in range(j, i)) * X[i][i]
    return _stack_matrix(X)


def _transpose(A):
    return jnp.swapaxes(A, -1, -2)


def bartlett_shapes(nu, dim: int):
    """[..., dim] gamma shapes of Bartlett's diagonal: chi²(nu - dim + 1 + j) / 2 is
    Gamma((nu - dim + 1 + j) / 2), coordinates in reverse order (see :func:`bartlett_factor`)."""
    nu = jnp.asarray(nu, jnp.float32)
    return 0.5 * (nu[..., None] - jnp.arange(dim - 1, -1, -1, dtype=jnp.float32))


def bartlett_from(log_g, z):
    """Bartlett's A from its draws: ``log_g [..., dim]`` log Gamma(:func:`bartlett_shapes`)
    variates and ``z [..., dim, dim]`` standard normals (those above the diagonal are used)."""
    dim = log_g.shape[-1]
    diag = jnp.exp(0.5 * (jnp.log(2.0) + log_g))
    return jnp.triu(z, 1) + diag[..., :, None] * jnp.eye(dim)


def bartlett_factor(key, nu, dim: int):
    """Upper-triangular A with A Aᵀ ~ Wishart(nu, I_dim): Bartlett's decomposition with the
    order of the coordinates reversed, so diag j is sqrt(chi²(nu - dim + 1 + j)) and the
    entries above it are standard normals."""
    k_diag, k_off = jax.random.split(key)
    nu = jnp.asarray(nu, jnp.float32)
    return bartlett_from(log_gamma(k_diag, bartlett_shapes(nu, dim)),
                         normals(k_off, nu.shape + (dim, dim)))


def inverse_wishart_factors(key, nu, Psi):
    """(M, M⁻¹), both upper triangular, with Σ = (M Mᵀ)⁻¹ ~ IW(nu, Psi), batched over leading
    axes; requires nu > dim - 1.

    With Psi = R Rᵀ (R lower) and Bartlett A (upper), Σ⁻¹ = R⁻ᵀ A Aᵀ R⁻¹ ~ Wishart(nu, Psi⁻¹),
    so M = R⁻ᵀ A. A Gaussian log-density needs only M (Mahalanobis ‖Mᵀ(x-μ)‖², log det Σ⁻¹ =
    2 Σ_j log M_jj), Σ = M⁻ᵀ M⁻¹, and μ ~ N(m, Σ/κ) is m + M⁻ᵀ z / √κ.
    """
    return inverse_wishart_from(bartlett_factor(key, nu, Psi.shape[-1]), Psi)


def inverse_wishart_from(A, Psi):
    """:func:`inverse_wishart_factors` given Bartlett's A (:func:`bartlett_from`): callers that
    draw many gamma variates at once draw A's with them (each sampler call is a separate
    piece of the compiled program, seconds of XLA's time)."""
    R = _cholesky(jnp.asarray(Psi, jnp.float32))
    R_inv = _lower_inverse(R)
    A_inv = _transpose(_lower_inverse(_transpose(A)))
    return tiny_matmul(_transpose(R_inv), A), tiny_matmul(A_inv, _transpose(R))


def inverse_wishart(key, nu, Psi):
    """Σ ~ IW(nu, Psi) (density ∝ |Σ|^-(nu+d+1)/2 exp(-tr(Psi Σ⁻¹)/2)), batched over leading axes."""
    M_inv = inverse_wishart_factors(key, nu, Psi)[1]
    return tiny_matmul(_transpose(M_inv), M_inv)


def gaussian_information(key, P, h):
    """x ~ N(P⁻¹ h, P⁻¹) from the information form (precision P [..., D, D], h [..., D]):
    with P = R Rᵀ, x = R⁻ᵀ (R⁻¹ h + z)."""
    R_inv = _lower_inverse(_cholesky(jnp.asarray(P, jnp.float32)))
    w = tiny_matvec(R_inv, h) + normals(key, h.shape)
    return tiny_matvec(_transpose(R_inv), w)
