"""Baselines that know nothing of words: k-means on the teaching positions x_{T_o}, with k the
number of true concepts or k chosen by BIC, scored by ARI_C beside the model so that a run
always shows whether the words helped.

k is traced, not static: the centres live in a fixed ``K_MAX`` rows and the rows ≥ k are
masked, so every k (and a ``vmap`` over many) shares one compilation.
"""

from __future__ import annotations

from functools import partial
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import xlogy

from spcoa_jax.errors import SpcoaError
from spcoa_jax.experiments.results import mean_std
from spcoa_jax.metrics import ari

BASELINES = ("kmeans",)
K_MAX = 32
"""Centre rows held for every k (k ≤ K_MAX)."""
STARTS = 20
ITERATIONS = 100
K_BIC_MAX = 30
STREAM = 0x6B6D
"""Folded into a seed's key so the baseline never shares draws with the model's keys."""


class KMeans(NamedTuple):
    """The best of several k-means starts."""

    labels: jnp.ndarray    # [N] cluster of each x_t, 0 .. k−1
    mu: jnp.ndarray        # [K_MAX, D] centres (rows ≥ k unused)
    inertia: jnp.ndarray   # [] Σ_t ‖x_t − μ_{labels_t}‖² of the best start
    inertias: jnp.ndarray  # [starts] every start's inertia


class Chosen(NamedTuple):
    """k-means at the k of lowest BIC."""

    k: jnp.ndarray       # []
    labels: jnp.ndarray  # [N]


class KMeansScore(NamedTuple):
    """One seed's baseline: k and ARI_C at the true number of concepts and at the BIC k."""

    k_true: int
    ari_true: float
    k_bic: int
    ari_bic: float


def _sq_dist(x, mu):
    """[N, K] squared distances ‖x_t − μ_j‖²."""
    return jnp.sum((x[:, None, :] - mu[None, :, :]) ** 2, -1)


def _assign(x, mu, k):
    """Nearest of the first k centres: (labels [N], squared distance [N])."""
    d2 = jnp.where(jnp.arange(K_MAX) < k, _sq_dist(x, mu), jnp.inf)
    return jnp.argmin(d2, 1), jnp.min(d2, 1)


def plusplus(key, x, k):
    """k-means++ seeding (Arthur & Vassilvitskii 2007): the first centre uniform, each next
    drawn ∝ its squared distance to the nearest centre so far, by inverse CDF of one uniform
    per centre drawn up front; so the first k centres do not depend on how many more are
    asked."""
    n = x.shape[0]
    u = jax.random.uniform(key, (K_MAX,), minval=jnp.finfo(jnp.float32).tiny)
    first = x[jnp.minimum((u[0] * n).astype(jnp.int32), n - 1)]
    mu = jnp.broadcast_to(first, (K_MAX, x.shape[1]))
    d2 = jnp.sum((x - first) ** 2, -1)

    def _step(j, carry):
        mu, d2 = carry
        cdf = jnp.cumsum(jnp.where(d2.sum() > 0, d2, 1.0))  # all on centres: draw uniformly
        c = x[jnp.minimum(jnp.sum(cdf < u[j] * cdf[-1]), n - 1)]  # never a zero-weight point
        d2 = jnp.where(j < k, jnp.minimum(d2, jnp.sum((x - c) ** 2, -1)), d2)
        return mu.at[j].set(c), d2

    return jax.lax.fori_loop(1, K_MAX, _step, (mu, d2))[0]


def lloyd(x, mu, k, iterations: int = ITERATIONS):
    """Lloyd's iterations from centres ``mu`` until no label changes (at most ``iterations``);
    an emptied cluster keeps its centre. Returns (labels, mu, inertia)."""
    labels, _ = _assign(x, mu, k)

    def _step(carry):
        mu, labels, _, i = carry
        one = jax.nn.one_hot(labels, K_MAX, dtype=x.dtype)
        n = one.sum(0)[:, None]
        mu = jnp.where(n > 0, one.T @ x / jnp.maximum(n, 1.0), mu)
        new, _ = _assign(x, mu, k)
        return mu, new, jnp.any(new != labels), i + 1

    mu, labels, _, _ = jax.lax.while_loop(lambda c: c[2] & (c[3] < iterations), _step,
                                          (mu, labels, jnp.array(True), 0))
    labels, d2 = _assign(x, mu, k)
    return labels, mu, d2.sum()


@partial(jax.jit, static_argnames=("starts", "iterations"))
def _kmeans(key, x, k, starts: int, iterations: int) -> KMeans:
    def _start(key):
        return lloyd(x, plusplus(key, x, k), k, iterations)

    labels, mu, inertia = jax.vmap(_start)(jax.random.split(key, starts))
    best = jnp.argmin(inertia)
    return KMeans(labels[best], mu[best], inertia[best], inertia)


def _check_k(k, n: int) -> None:
    if isinstance(k, (int, np.integer)) and not 1 <= k <= min(K_MAX, n):
        raise SpcoaError(f"k-means needs 1 ≤ k ≤ min({K_MAX}, N = {n}), got k = {k}")


def kmeans(key, x, k, starts: int = STARTS, iterations: int = ITERATIONS) -> KMeans:
    """k-means of x [N, D] into k clusters: k-means++ seeding and Lloyd's iterations from each
    of ``starts`` keys split from ``key``, the start of lowest inertia kept. ``k`` may be
    traced (1 ≤ k ≤ K_MAX); every k shares one compilation."""
    x = jnp.asarray(x, jnp.float32)
    _check_k(k, x.shape[0])
    return _kmeans(key, x, k, starts, iterations)


def bic(x, labels, inertia, k):
    """BIC of a k-means fit as a spherical Gaussian mixture with one pooled variance
    σ² = inertia / (D (N − k)) (x-means, Pelleg & Moore 2000): −2 log L + p log N with
    log L = Σ_j n_j log(n_j / N) − N D/2 log(2πσ²) − D (N − k)/2 and p = (k − 1) + k D + 1.
    One pooled variance, not one per cluster, so a cluster of one point is no singularity."""
    n, d = x.shape
    counts = jax.nn.one_hot(labels, K_MAX, dtype=jnp.float32).sum(0)
    var = jnp.maximum(inertia / (d * (n - k)), jnp.finfo(jnp.float32).tiny)
    log_l = (jnp.sum(xlogy(counts, counts / n)) - 0.5 * n * d * jnp.log(2 * jnp.pi * var)
             - 0.5 * d * (n - k))
    return -2.0 * log_l + ((k - 1) + k * d + 1) * jnp.log(n)


@partial(jax.jit, static_argnames=("k_max", "starts", "iterations"))
def _kmeans_bic(key, x, k_max: int, starts: int, iterations: int) -> Chosen:
    ks = jnp.arange(1, k_max + 1)
    fits = jax.vmap(lambda k: _kmeans(key, x, k, starts, iterations))(ks)
    scores = jax.vmap(lambda f, k: bic(x, f.labels, f.inertia, k))(fits, ks)
    best = jnp.argmin(scores)
    return Chosen(ks[best], fits.labels[best])


def kmeans_bic(key, x, k_max: int = K_BIC_MAX, starts: int = STARTS,
               iterations: int = ITERATIONS) -> Chosen:
    """k-means at the k of lowest :func:`bic` over k = 1 .. min(k_max, N − 1); each k is
    :func:`kmeans` with the same ``key``, so its labels are those of ``kmeans(key, x, k)``."""
    x = jnp.asarray(x, jnp.float32)
    top = min(k_max, x.shape[0] - 1, K_MAX)
    if top < 1:
        raise SpcoaError(f"BIC over k needs at least 2 positions, got {x.shape[0]}")
    return _kmeans_bic(key, x, top, starts, iterations)


def seed_key(seed: int):
    """The baseline's key of seed s: ``key(s)`` folded with :data:`STREAM`."""
    return jax.random.fold_in(jax.random.key(seed), STREAM)


def kmeans_seed(seed: int, x, labels) -> KMeansScore:
    """Seed s's k-means baseline against the true concepts ``labels`` [N]: at k = the number of
    distinct labels and at the BIC k, each with its ARI_C."""
    labels = np.asarray(labels)
    k_true = int(np.unique(labels).size)
    _check_k(k_true, len(labels))
    key, truth, nb = seed_key(seed), jnp.asarray(labels), int(labels.max()) + 1
    fit, chosen = kmeans(key, x, k_true), kmeans_bic(key, x)
    return KMeansScore(k_true, float(ari(fit.labels, truth, K_MAX, nb)),
                       int(chosen.k), float(ari(chosen.labels, truth, K_MAX, nb)))


def kmeans_report(teaching_of: Callable, seeds: int, seed_offset: int = 0) -> dict:
    """What ``spcoa learn --baseline kmeans`` reports over seeds seed_offset .. +seeds−1 of
    ``teaching_of(s)`` (a :class:`~spcoa_jax.experiments.teaching.Teaching`): ``k_true`` (its k,
    an int where every seed has the same, and ARI_C) and ``k_bic`` (k and ARI_C), each over
    seeds as ``{mean, std, n}``."""
    scores = []
    for seed in range(seed_offset, seed_offset + seeds):
        teaching = teaching_of(seed)
        if teaching.labels is None:
            raise SpcoaError("--baseline kmeans is scored against the ground-truth labels, "
                             "and this teaching has none (explicit files: give --labels)")
        scores.append(kmeans_seed(seed, teaching.x, teaching.labels))
    k_true = {s.k_true for s in scores}
    return {"k_true": {"k": k_true.pop() if len(k_true) == 1 else mean_std([s.k_true for s in scores]),
                       "ARI_C": mean_std([s.ari_true for s in scores])},
            "k_bic": {"k": mean_std([s.k_bic for s in scores]),
                      "ARI_C": mean_std([s.ari_bic for s in scores])}}
