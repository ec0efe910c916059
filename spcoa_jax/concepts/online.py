"""Online SpCoA: spatial concepts learned one teaching event at a time, by a particle filter
over the indices (as the authors' later SpCoSLAM learns; this is its concept part).

The model is batch learning's: the template word model (:mod:`~spcoa_jax.concepts.switch`)
with β0, V0 and β_bg on the same hyper-priors (:data:`GRIDS`; each particle holds its values).
Event t has a concept C_t, a position distribution i_t, a sentence template g_t, and each word
token a switch s_tn (a concept word from W_{C_t}, or a background word from the template's
ψ_{g_t}); Θ = {W, ψ, ρ, λ, μ, Σ, φ, π} is integrated out. After event t the
posterior over the indices of events 1..t is held by R weighted particles, each with its indices
and the counts they imply. Event t + 1 comes in and each particle

1. draws (C, i, g, s) of the event from its exact conditional given the particle's indices,
   every switch pattern of the utterance's tokens enumerated (2^T for T tokens):

       p(C = l, i = k, g, s | ·) ∝ (n_l + γ/L) (n_lk + α/K) / (n_l + α) · p(x | x of k)
                                  · (u_g + η/G) · p(tokens, s | concept l's words, ψ_g's, λ),

   the position term a ratio of two NIW evidences and the word term a product of Pólya urn
   predictives, token by token; the particle is reweighted by the event's predictive, the sum
   of these terms (the optimal proposal);
2. the particles are resampled (systematic) when their effective sample size falls below
   ``ess`` · R;
3. each particle is rejuvenated by ``sweeps`` Gibbs sweeps over the last ``lag`` events, each
   event's indices drawn from the same conditional with its own counts removed, then its
   hyper-parameters drawn from theirs: moves that leave the posterior invariant and touch at
   most ``lag`` events, so a step's cost does not grow with t.

Shapes are those of the whole teaching (N events; C = −1 marks one not yet heard, whose one-hot
row is zero, so it counts nowhere): step t reuses step 1's program. ``words="all"`` keeps only
the all-concept pattern: the paper's word model. A step reports the particle of the highest
collapsed joint (:func:`log_joint`), as batch selection picks a chain.
"""

from __future__ import annotations

import itertools
import time
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import gammaln

from kernels.resampling import systematic
from kernels.samplers import gumbels
from spcoa_jax.concepts.hyper import Counts, Hyper, log_niw_evidence_per_k
from spcoa_jax.concepts.hyperprior import BETA_BG_GRID, HyperPrior
from spcoa_jax.errors import SpcoaError

WORD_MODELS = ("templates", "all")
PARTICLES, LAG, SWEEPS, ESS = 30, 10, 2, 0.5
"""The defaults of :class:`OnlineSettings` (chosen on development data: docs/log.md)."""
ONLINE_HYPER = Hyper()
"""The online learner's hyper-parameters (β0, V0 and β_bg where :data:`GRIDS` gives no grid)."""
GRIDS = (HyperPrior().beta0, HyperPrior().V0, BETA_BG_GRID)
"""The uniform hyper-priors of (β0, v with V0 = v·I, β_bg): batch learning's grids
(``experiments.learning.model_spec``); None keeps :data:`ONLINE_HYPER`'s value."""
MAX_TOKENS = 10
"""The most word tokens an utterance may have: its switch patterns (2^T) are enumerated."""
UNSEEN = -1
"""C, i and g of an event not yet heard (its one-hot rows are zero: it counts nowhere)."""
INSERT, RESAMPLE, REJUVENATE, HYPER = range(4)
"""fold_in numbers of a step's draws."""


class OnlineSettings(NamedTuple):
    """R particles, the rejuvenation window (the last ``lag`` events; 0: none) and its Gibbs
    sweeps, the ESS fraction below which the particles are resampled, and the word model."""

    particles: int = PARTICLES
    lag: int = LAG
    sweeps: int = SWEEPS
    ess: float = ESS
    words: str = "templates"
    grids: tuple = GRIDS


class Stats(NamedTuple):
    """One particle's counts of the events heard so far (positions about the events' centre)."""

    n_l: jax.Array    # [L] events per concept
    n_kl: jax.Array   # [K, L] events per (position distribution, concept)
    n_vl: jax.Array   # [V, L] concept tokens per (word, concept)
    n_lw: jax.Array   # [L] concept tokens per concept
    m_vg: jax.Array   # [V, G] background tokens per (word, template)
    m_g: jax.Array    # [G] background tokens per template
    u_g: jax.Array    # [G] events per template
    S: jax.Array      # [2] concept and background tokens in all
    n_k: jax.Array    # [K] events per position distribution
    sx_k: jax.Array   # [K, D] Σ (x − centre)
    sxx_k: jax.Array  # [K, D, D] Σ (x − centre)(x − centre)ᵀ


class Particles(NamedTuple):
    """R particles (every field has a leading axis R)."""

    C: jax.Array      # [R, N] concept of each event (UNSEEN before it is heard)
    i: jax.Array      # [R, N] position distribution
    g: jax.Array      # [R, N] sentence template
    s: jax.Array      # [R, N, T] 1 where a token is a concept word
    stats: Stats
    log_w: jax.Array  # [R] normalized log weights
    h: jax.Array      # [R, 3] each particle's (β0, v, β_bg), V0 = v·I


class Events(NamedTuple):
    """The teaching events in their order: positions about a centre, words as tokens."""

    x: jax.Array       # [N, D] x_t − centre
    tokens: jax.Array  # [N, T] word index of each token (0 where padded)
    mask: jax.Array    # [N, T] 1 for a real token
    centre: jax.Array  # [D] the first event's position (a fixed frame: the model is unchanged)


def events(x, O) -> Events:
    """Events of positions x [N, D] and word counts O [N, V] (integer counts: one token each)."""
    x = np.asarray(x, np.float32)
    O = np.asarray(O)
    if np.any(O != np.round(O)) or np.any(O < 0):
        raise SpcoaError("the online learner takes whole word counts (transcribed or segmented "
                         "words), not weighted ones", key="O")
    rows = [np.repeat(np.arange(O.shape[1]), O[t].astype(int)) for t in range(O.shape[0])]
    T = max(1, max(len(r) for r in rows))
    if T > MAX_TOKENS:
        raise SpcoaError(f"an utterance has {T} word tokens; the online learner enumerates each "
                         f"utterance's switch patterns and takes at most {MAX_TOKENS}", key="O")
    tokens = np.zeros((len(rows), T), np.int32)
    mask = np.zeros((len(rows), T), np.float32)
    for t, r in enumerate(rows):
        tokens[t, :len(r)], mask[t, :len(r)] = r, 1.0
    return Events(jnp.asarray(x - x[0]), jnp.asarray(tokens), jnp.asarray(mask),
                  jnp.asarray(x[0]))


def empty_particles(key, R: int, ev: Events, V: int, hyper: Hyper,
                    grids: tuple = GRIDS) -> Particles:
    """R particles before the first event: no index set, each hyper-parameter with a grid drawn
    from its uniform prior (the others at ``hyper``'s values)."""
    L, K, G = hyper.L, hyper.K, hyper.G
    (N, T), D = ev.tokens.shape, ev.x.shape[1]
    z = jnp.zeros
    stats = Stats(z((R, L)), z((R, K, L)), z((R, V, L)), z((R, L)), z((R, V, G)), z((R, G)),
                  z((R, G)), z((R, 2)), z((R, K)), z((R, K, D)), z((R, K, D, D)))
    unseen = jnp.full((R, N), UNSEEN, jnp.int32)
    fixed = (hyper.beta0, hyper.V0[0][0], hyper.beta_bg)
    h = jnp.stack([jnp.full(R, v, jnp.float32) if grid is None else
                   jnp.asarray(grid, jnp.float32)[jax.random.randint(k, (R,), 0, len(grid))]
                   for v, grid, k in zip(fixed, grids, jax.random.split(key, 3))], axis=1)
    return Particles(unseen, unseen, unseen, z((R, N, T)), stats,
                     jnp.full(R, -np.log(R), jnp.float32), h)


def at_values(hyper: Hyper, h) -> Hyper:
    """``hyper`` with a particle's (β0, v, β_bg) ``h`` [3] (traced values)."""
    D = len(hyper.V0)
    return hyper._replace(beta0=h[0], V0=h[1] * jnp.eye(D), beta_bg=h[2])


def patterns(T: int) -> jax.Array:
    """[2^T, T] every switch pattern of T tokens (1: concept word)."""
    return jnp.asarray(list(itertools.product((0.0, 1.0), repeat=T)), jnp.float32)


def _add(s: Stats, x, tokens, mask, l, k, g, switch, sign) -> Stats:
    """``s`` with one event (position x, its tokens and their switches) at (l, k, g) added
    (sign 1) or removed (−1); an UNSEEN event changes nothing."""
    w = sign * (l >= 0)
    ol = jax.nn.one_hot(l, s.n_l.shape[0], dtype=jnp.float32)
    ok = jax.nn.one_hot(k, s.n_k.shape[0], dtype=jnp.float32)
    og = jax.nn.one_hot(g, s.u_g.shape[0], dtype=jnp.float32)
    c, b = w * switch * mask, w * (1.0 - switch) * mask        # signed concept / background
    return Stats(s.n_l + w * ol, s.n_kl + w * ok[:, None] * ol[None, :],
                 s.n_vl.at[tokens].add(c[:, None] * ol[None, :]), s.n_lw + jnp.sum(c) * ol,
                 s.m_vg.at[tokens].add(b[:, None] * og[None, :]), s.m_g + jnp.sum(b) * og,
                 s.u_g + w * og, s.S + jnp.stack([jnp.sum(c), jnp.sum(b)]),
                 s.n_k + w * ok, s.sx_k + w * ok[:, None] * x,
                 s.sxx_k + w * ok[:, None, None] * jnp.outer(x, x))


def _niw(s: Stats, centre) -> Counts:
    """The positions' counts as :class:`~spcoa_jax.concepts.hyper.Counts` (the rest unread)."""
    return Counts(s.n_l, s.n_kl.T, None, s.n_k, s.sx_k, s.sxx_k, centre)


def _urn(table, total, tokens, part, mask, prior: float, V: int):
    """[P, M] log Π_n (table[w_n] + prior + earlier like tokens) / (total + V prior + earlier
    tokens) over the tokens of each pattern's ``part`` [P, T] (its concept or background
    tokens), for each of M urns (``table`` [V, M], ``total`` [M]): a Pólya urn's sequential
    predictive, the Dirichlet–multinomial of the tokens in order."""
    T = tokens.shape[0]
    before = jnp.tril(jnp.ones((T, T)), -1)                        # [n, m]: m before n
    like = before * (tokens[:, None] == tokens[None, :])
    taken = part * mask                                            # [P, T]
    same, earlier = taken @ like.T, taken @ before.T               # [P, T]
    num = jnp.log(table[tokens][None] + prior + same[:, :, None])  # [P, T, M]
    den = jnp.log(total[None, None] + V * prior + earlier[:, :, None])
    return jnp.einsum("pt,ptm->pm", taken, num - den)


class Conditional(NamedTuple):
    """An event's conditional given the other events' indices, factored: given the switch
    pattern p the concept and the template are independent, so (C, g, p) needs no [L, G, P]
    table. Each term is up to a constant shared by every particle."""

    concept: jax.Array   # [P, L] log p(C = l, its words under p, x | ·), i_t summed out
    template: jax.Array  # [P, G] log p(g, its words under p | ·)
    pattern: jax.Array   # [P] log p(p, x, O | ·), C and g summed out (−inf: not a pattern)
    spots: jax.Array     # [K, L] log p(i = k | C = l, x, ·)

    @property
    def joint(self):
        """[L, G, P] log p(C = l, g, p, x, O | ·): the dense table (for checks)."""
        lse = jax.nn.logsumexp
        switch = self.pattern - lse(self.concept, axis=1) - lse(self.template, axis=1)
        return self.concept.T[:, None, :] + self.template.T[None, :, :] + switch

    @property
    def log_predictive(self):
        """log p(x, O | ·): the event's predictive, its particle's weight."""
        return jax.nn.logsumexp(self.pattern)


def log_conditional(s: Stats, ev: Events, t, hyper: Hyper, V: int, pats) -> Conditional:
    """Event t's :class:`Conditional` given the counts ``s`` of the other events."""
    x, tokens, mask = ev.x[t], ev.tokens[t], ev.mask[t]
    c = _niw(s, ev.centre)
    with_x = c._replace(n_k=c.n_k + 1.0, sx_k=c.sx_k + x, sxx_k=c.sxx_k + jnp.outer(x, x))
    position = log_niw_evidence_per_k(with_x, hyper) - log_niw_evidence_per_k(c, hyper)
    spots = jnp.log(s.n_kl + hyper.alpha / hyper.K) + position[:, None]            # [K, L]
    concept = (jnp.log(s.n_l + hyper.gamma / hyper.L) - jnp.log(s.n_l + hyper.alpha)
               + jax.nn.logsumexp(spots, axis=0))                                  # [L]
    words_c = _urn(s.n_vl, s.n_lw, tokens, pats, mask, hyper.beta0, V)             # [P, L]
    words_b = _urn(s.m_vg, s.m_g, tokens, 1.0 - pats, mask, hyper.beta_bg, V)      # [P, G]
    both = jnp.stack([pats, 1.0 - pats]) * mask                                    # [2, P, T]
    seen = jnp.cumsum(both, axis=2) - both                                         # before n
    prior_ab = jnp.asarray([hyper.lambda_a, hyper.lambda_b])
    total = jnp.cumsum(mask) - mask
    switch = (jnp.sum(both * jnp.log(prior_ab[:, None, None] + s.S[:, None, None] + seen),
                      axis=(0, 2))
              - jnp.sum(mask * jnp.log(prior_ab.sum() + s.S.sum() + total)))        # [P]
    by_concept = concept[None, :] + words_c
    by_template = jnp.log(s.u_g + hyper.eta / hyper.G)[None, :] + words_b
    # a pattern with a switch on a padded token repeats one without (one pattern: the paper's
    # model, every real token a concept word)
    valid = jnp.all(pats * (1.0 - mask) == 0.0, axis=1) | (pats.shape[0] == 1)
    pattern = (switch + jax.nn.logsumexp(by_concept, axis=1)
               + jax.nn.logsumexp(by_template, axis=1))
    return Conditional(by_concept, by_template, jnp.where(valid, pattern, -jnp.inf),
                       spots - jax.nn.logsumexp(spots, axis=0))


def _draw(key, s: Stats, ev: Events, t, hyper: Hyper, V: int, pats):
    """(l, k, g, switches, log predictive) of event t drawn from its conditional: the pattern,
    then the concept and the template given it, then the spot given the concept."""
    cond = log_conditional(s, ev, t, hyper, V, pats)
    (P, L), G, K = cond.concept.shape, cond.template.shape[1], cond.spots.shape[0]
    noise = gumbels(key, (P + L + G + K,))
    p = jnp.argmax(cond.pattern + noise[:P])
    l = jnp.argmax(cond.concept[p] + noise[P:P + L]).astype(jnp.int32)
    g = jnp.argmax(cond.template[p] + noise[P + L:P + L + G]).astype(jnp.int32)
    k = jnp.argmax(cond.spots[:, l] + noise[P + L + G:]).astype(jnp.int32)
    return l, k, g, pats[p], cond.log_predictive


def _set(C, i, g, sw, t, l, k, gg, switch):
    return C.at[t].set(l), i.at[t].set(k), g.at[t].set(gg), sw.at[t].set(switch)


def _insert(key, C, i, g, sw, s: Stats, h, ev: Events, t, hyper: Hyper, V: int, pats):
    """Event t drawn from its conditional (the optimal proposal): (C, i, g, s, stats, log
    predictive)."""
    l, k, gg, switch, log_pred = _draw(key, s, ev, t, at_values(hyper, h), V, pats)
    s = _add(s, ev.x[t], ev.tokens[t], ev.mask[t], l, k, gg, switch, 1.0)
    return (*_set(C, i, g, sw, t, l, k, gg, switch), s, log_pred)


def _rejuvenate(key, C, i, g, sw, s: Stats, h, ev: Events, t, hyper: Hyper, V: int, pats,
                lag: int, sweeps: int):
    """``sweeps`` Gibbs sweeps over events t − lag + 1 .. t (those ≥ 0), in order: each event's
    counts removed, its indices drawn from the conditional, its counts added back."""
    order = jnp.tile(t - lag + 1 + jnp.arange(lag), sweeps)
    hyper = at_values(hyper, h)

    def _one(carry, kj):
        C, i, g, sw, s = carry
        key, j = kj
        live, j = j >= 0, jnp.maximum(j, 0)
        x, tokens, mask = ev.x[j], ev.tokens[j], ev.mask[j]
        rest = _add(s, x, tokens, mask, C[j], i[j], g[j], sw[j], -1.0)
        l, k, gg, switch, _ = _draw(key, rest, ev, j, hyper, V, pats)
        l, k, gg = (jnp.where(live, a, b) for a, b in ((l, C[j]), (k, i[j]), (gg, g[j])))
        switch = jnp.where(live, switch, sw[j])
        s = _add(rest, x, tokens, mask, l, k, gg, switch, 1.0)
        return (*_set(C, i, g, sw, j, l, k, gg, switch), s), None

    keys = jax.random.split(key, order.shape[0])
    return jax.lax.scan(_one, (C, i, g, sw, s), (keys, order))[0]


def word_patterns(T: int, words: str) -> jax.Array:
    """The switch patterns the word model allows: all of them, or (``"all"``, the paper's
    model) only every token a concept word."""
    if words not in WORD_MODELS:
        raise SpcoaError(f"word model {words!r}, expected one of {', '.join(WORD_MODELS)}",
                         key="words")
    return patterns(T) if words == "templates" else jnp.ones((1, T), jnp.float32)


def _draw_values(key, s: Stats, h, hyper: Hyper, V: int, centre, grids: tuple):
    """Each hyper-parameter with a grid drawn in turn from its conditional given the counts and
    the others: the collapsed joint at each grid value (its prior is uniform)."""
    for j, grid in enumerate(grids):
        if grid is None:
            continue
        values = jnp.asarray(grid, jnp.float32)
        lj = jax.vmap(lambda v: log_joint(s, at_values(hyper, h.at[j].set(v)), V, centre))(
            values)
        pick = jnp.argmax(lj + gumbels(jax.random.fold_in(key, j), lj.shape))
        h = h.at[j].set(values[pick])
    return h


@partial(jax.jit, static_argnames=("hyper", "settings", "V"))
def online_step(key, p: Particles, ev: Events, t, *, hyper: Hyper, settings: OnlineSettings,
                V: int):
    """Event ``t`` into the particles: insert (and reweight), resample if the ESS is low,
    rejuvenate the indices of the last events and the hyper-parameters. Returns the particles
    and whether they were resampled."""
    R = p.C.shape[0]
    pats = word_patterns(ev.tokens.shape[1], settings.words)
    keys = jax.random.split(jax.random.fold_in(key, INSERT), R)
    *idx, s, log_pred = jax.vmap(_insert, in_axes=(0,) * 7 + (None,) * 5)(
        keys, p.C, p.i, p.g, p.s, p.stats, p.h, ev, t, hyper, V, pats)
    log_w = p.log_w + log_pred
    log_w = log_w - jax.nn.logsumexp(log_w)
    resample = 1.0 / jnp.sum(jnp.exp(2.0 * log_w)) < settings.ess * R
    pick = jnp.where(resample, systematic(jax.random.fold_in(key, RESAMPLE), log_w, R),
                     jnp.arange(R))
    idx, s, h = jax.tree.map(lambda a: a[pick], (idx, s, p.h))
    log_w = jnp.where(resample, -jnp.log(jnp.float32(R)), log_w)
    if settings.lag and settings.sweeps:
        keys = jax.random.split(jax.random.fold_in(key, REJUVENATE), R)
        *idx, s = jax.vmap(_rejuvenate, in_axes=(0,) * 7 + (None,) * 7)(
            keys, *idx, s, h, ev, t, hyper, V, pats, settings.lag, settings.sweeps)
    keys = jax.random.split(jax.random.fold_in(key, HYPER), R)
    h = jax.vmap(_draw_values, in_axes=(0, 0, 0) + (None,) * 4)(
        keys, s, h, hyper, V, ev.centre, settings.grids)
    return Particles(*idx, s, log_w, h), resample


def log_joint(s: Stats, hyper: Hyper, V: int, centre):
    """log p(x, tokens, C, i, g, s | h) of the events a particle has heard, Θ integrated out:
    the Dirichlet–multinomials of the concepts, spots, templates, concept and background words
    (tokens in order) and switches, and the positions' NIW evidence."""
    L, K, G = hyper.L, hyper.K, hyper.G

    def dm(n, a, axis=-1):  # log DirMult of ordered draws with counts n, prior a each
        m = n.shape[axis]
        return (gammaln(m * a) - gammaln(m * a + n.sum(axis))
                + jnp.sum(gammaln(n + a) - gammaln(a), axis=axis))

    a, b = hyper.lambda_a, hyper.lambda_b
    return (dm(s.n_l, hyper.gamma / L) + jnp.sum(dm(s.n_kl, hyper.alpha / K, axis=0))
            + dm(s.u_g, hyper.eta / G) + jnp.sum(dm(s.n_vl, hyper.beta0, axis=0))
            + jnp.sum(dm(s.m_vg, hyper.beta_bg, axis=0))
            + gammaln(a + b) - gammaln(a) - gammaln(b) + gammaln(a + s.S[0]) + gammaln(b + s.S[1])
            - gammaln(a + b + s.S.sum())
            + jnp.sum(log_niw_evidence_per_k(_niw(s, centre), hyper)))


@partial(jax.jit, static_argnames=("hyper", "V"))
def particle_joints(p: Particles, centre, *, hyper: Hyper, V: int):
    """[R] :func:`log_joint` of each particle at its hyper-parameters."""
    return jax.vmap(lambda s, h: log_joint(s, at_values(hyper, h), V, centre))(p.stats, p.h)


def posterior_log_W(s: Stats, beta0):
    """[L, V] log E[W_l | the particle's concept tokens]: (n_lv + β0) / (n_l + V β0)."""
    V = s.n_vl.shape[0]
    return jnp.log((s.n_vl.T + beta0) / (s.n_lw[:, None] + V * beta0))


class OnlineResult(NamedTuple):
    """The final particles, the selected particle (``best``) and its indices, and per step the
    selected particle's concepts, the step's seconds (the first includes compiling) and whether
    the particles were resampled."""

    particles: Particles
    best: int
    C: np.ndarray        # [N]
    i: np.ndarray        # [N]
    C_steps: list        # per step t, C_{1:t} of the particle selected after it
    seconds: list
    resampled: list


def learn_online(key, x, O, hyper: Hyper = ONLINE_HYPER,
                 settings: OnlineSettings = OnlineSettings(), on_step=None) -> OnlineResult:
    """The events (x [N, D], O [N, V] whole word counts, in teaching order) through the filter.
    ``on_step(t, C_{1:t})`` is called after each step. Event t draws from ``fold_in(key, t)``,
    the particles' start (their hyper-parameters) from ``fold_in(key, N)``."""
    ev = events(x, O)
    V = int(np.asarray(O).shape[1])
    p = empty_particles(jax.random.fold_in(key, ev.x.shape[0]), settings.particles, ev, V, hyper,
                        settings.grids)
    C_steps, seconds, resampled = [], [], []
    for t in range(ev.x.shape[0]):  # the events arrive one at a time: the loop is time itself
        start = time.perf_counter()
        p, r = online_step(jax.random.fold_in(key, t), p, ev, t, hyper=hyper,
                           settings=settings, V=V)
        best = int(jnp.argmax(particle_joints(p, ev.centre, hyper=hyper, V=V)))
        C = np.asarray(p.C[best, :t + 1])
        seconds.append(time.perf_counter() - start)
        C_steps.append(C)
        resampled.append(bool(r))
        if on_step is not None:
            on_step(t, C)
    return OnlineResult(p, best, C_steps[-1], np.asarray(p.i[best]), C_steps, seconds,
                        resampled)
