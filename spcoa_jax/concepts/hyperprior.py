"""Hyper-parameters the data chooses: discrete log-uniform hyper-priors on β0, V0, α and γ, each
drawn every sweep from its exact conditional (a "griddy" Gibbs step), and the log evidence with
the hyper-parameters summed over their grids, which scores a chain.

The paper fixes h for one home (β0 = 0.5, V0 = 0.1 m²); a real building spans 40 m and holds
another vocabulary. Each hyper-parameter touches one factor of the collapsed joint:

    β0: Π_l DirMult(n_l· | β0)   α: Π_l DirMult(n_l·k | α/K)   γ: DirMult(n_· | γ/L)
    V0 = v·I: Π_k NIW evidence of the positions of distribution k

so its conditional given the indices (Θ integrated out) is that factor on the grid times the
uniform prior; Θ is then drawn given the new value (a partially collapsed block, as the
collapsed sampler of :mod:`~spcoa_jax.concepts.gibbs`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import gammaln, logsumexp

from kernels.samplers import categorical
from spcoa_jax.concepts.hyper import (
    Counts,
    Hyper,
    counts,
    factor_terms,
    log_joint_collapsed,
    log_niw_evidence,
)


def log_grid(low: float, high: float, n: int) -> tuple[float, ...]:
    return tuple(float(v) for v in np.geomspace(low, high, n))


class HyperPrior(NamedTuple):
    """Grids of the uniform hyper-priors (plain tuples: hashable, static); None keeps the
    value of :class:`~spcoa_jax.concepts.hyper.Hyper` fixed. ``V0`` holds v in m², V0 = v·I."""

    beta0: tuple | None = log_grid(0.001, 1.0, 13)
    V0: tuple | None = log_grid(0.01, 10.0, 13)
    alpha: tuple | None = None
    gamma: tuple | None = None
    beta_bg: tuple | None = None   # the switch model's background words (its templates' ψ_g)


BETA_BG_GRID = log_grid(0.001, 1.0, 13)
"""β_bg's grid where the template model draws it (``experiments.learning.model_spec``)."""
FIXED = HyperPrior(None, None, None, None, None)
"""No hyper-priors: the values of ``Hyper`` (the paper's sampler)."""


def count_histogram(n, mask, max_count: int):
    """[max_count + 1] number of cells holding each integer count (cells outside ``mask`` left
    out): symmetric Dirichlet–multinomials depend on a count table only through it."""
    n = jnp.clip(jnp.round(n), 0, max_count).astype(jnp.int32)
    return jnp.zeros(max_count + 1, jnp.float32).at[n.reshape(-1)].add(
        jnp.broadcast_to(mask, n.shape).reshape(-1).astype(jnp.float32))


def log_dirichlet_multinomial_grid(n, mask, grid, per_cell: float, max_count: int):
    """[G] Σ_rows log DirMult(n_row | a) for each a = g · per_cell of the grid, over the cells of
    n [R, C] inside ``mask`` (integer counts of at most ``max_count``): G·(max_count + R)
    log-gammas instead of G·R·C."""
    a = jnp.asarray(grid, jnp.float32)[:, None] * per_cell                     # [G, 1]
    hist = count_histogram(n, mask, max_count)
    m = jnp.arange(max_count + 1, dtype=jnp.float32)
    cells = jnp.sum(hist * (gammaln(a + m) - gammaln(a)), axis=-1)             # [G]
    width = jnp.sum(jnp.broadcast_to(mask, n.shape).astype(jnp.float32), axis=-1)  # [R]
    totals = jnp.sum(jnp.where(mask, n, 0.0), axis=-1)                         # [R]
    rows = jnp.sum(gammaln(a * width) - gammaln(a * width + totals), axis=-1)
    return cells + rows


def sample_on_grid(key, log_weights, grid):
    """One value of ``grid`` drawn ∝ exp(log_weights) (the uniform prior cancels)."""
    return jnp.asarray(grid, jnp.float32)[categorical(key, log_weights)]


def log_mean_on_grid(log_weights):
    """log of the evidence averaged over the uniform prior of the grid."""
    return logsumexp(log_weights) - jnp.log(log_weights.shape[-1])


class HyperValues(NamedTuple):
    """The hyper-parameters one chain holds (arrays, so that they can be drawn per chain)."""

    beta0: jax.Array   # []
    V0: jax.Array      # [D, D]
    alpha: jax.Array   # []
    gamma: jax.Array   # []
    beta_bg: jax.Array  # []


def values_of(hyper: Hyper) -> HyperValues:
    return HyperValues(jnp.float32(hyper.beta0), jnp.asarray(hyper.V0, jnp.float32),
                       jnp.float32(hyper.alpha), jnp.float32(hyper.gamma),
                       jnp.float32(hyper.beta_bg))


def hyper_at(hyper: Hyper, values: HyperValues, prior: HyperPrior) -> Hyper:
    """``hyper`` with the values a chain holds for the hyper-parameters that ``prior`` samples
    (the others stay plain numbers, so a chain without hyper-priors compiles as before)."""
    return hyper._replace(**{name: getattr(values, name) for name in HyperValues._fields
                             if getattr(prior, name) is not None})


def background_grid_evidence(background, word_mask, grid, max_count: int):
    """[grid] Σ_g log DirMult(m_g· | β_bg) of the background table [G, V] at each β_bg."""
    mask = True if word_mask is None else word_mask[None, :]
    return log_dirichlet_multinomial_grid(background, mask, grid, 1.0, max_count)


def _grid_evidence(c: Counts, hyper: Hyper, prior: HyperPrior, word_mask, max_count: int,
                   background=None):
    """Per sampled hyper-parameter, [G] the log evidence of its factor at each grid value
    (β_bg's from the switch model's ``background`` table, where it has one)."""
    out = {}
    if prior.beta_bg is not None and background is not None:
        out["beta_bg"] = background_grid_evidence(background, word_mask, prior.beta_bg,
                                                  max_count)
    if prior.beta0 is not None:
        mask = True if word_mask is None else word_mask[None, :]
        out["beta0"] = log_dirichlet_multinomial_grid(c.n_lv, mask, prior.beta0, 1.0, max_count)
    if prior.alpha is not None:
        out["alpha"] = log_dirichlet_multinomial_grid(c.n_lk, True, prior.alpha, 1.0 / hyper.K,
                                                      max_count)
    if prior.gamma is not None:
        out["gamma"] = log_dirichlet_multinomial_grid(c.n_l[None], True, prior.gamma,
                                                      1.0 / hyper.L, max_count)
    if prior.V0 is not None:
        eye = jnp.eye(c.sx_k.shape[-1], dtype=jnp.float32)
        out["V0"] = jax.vmap(lambda v: log_niw_evidence(c, hyper._replace(V0=v * eye)))(
            jnp.asarray(prior.V0, jnp.float32))
    return out


BETA_BG_KEY = 4
"""β_bg's key in :func:`sample_hyper`: folded in apart from the first four's split, so they
draw as they did before β_bg had a hyper-prior."""


def sample_hyper(key, c: Counts, hyper: Hyper, values: HyperValues, prior: HyperPrior,
                 word_mask, max_count: int, background=None) -> HyperValues:
    """Each hyper-parameter of ``prior`` drawn from its conditional given the counts (Θ
    integrated out), the others kept; ``max_count`` bounds every integer count of ``c`` and of
    the switch model's ``background`` table [G, V] (β_bg's factor)."""
    evidence = _grid_evidence(c, hyper, prior, word_mask, max_count, background)
    keys = dict(zip(HyperValues._fields, jax.random.split(key, 4)))
    keys["beta_bg"] = jax.random.fold_in(key, BETA_BG_KEY)
    drawn = {name: sample_on_grid(keys[name], lw, getattr(prior, name))
             for name, lw in evidence.items()}
    if "V0" in drawn:
        drawn["V0"] = drawn["V0"] * jnp.eye(c.sx_k.shape[-1], dtype=jnp.float32)
    return values._replace(**drawn)


def log_joint_marginal(x, O, C, i, hyper: Hyper, prior: HyperPrior, word_mask, max_count: int):
    """log p(x, O, C, i) with Θ integrated out and each hyper-parameter of ``prior`` averaged
    over its grid (the others at ``hyper``'s values): a chain's score that does not depend on
    where its hyper-parameters last stood."""
    if prior == FIXED:
        return log_joint_collapsed(x, O, C, i, hyper, word_mask)
    c = counts(x, O, C, i, hyper.L, hyper.K)
    terms = factor_terms(c, hyper, word_mask)
    for name, lw in _grid_evidence(c, hyper, prior, word_mask, max_count).items():
        terms[name] = log_mean_on_grid(lw)
    return sum(terms.values())
