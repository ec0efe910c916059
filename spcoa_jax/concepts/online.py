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
row is zero, so it counts nowhere): step t reuses step 1's program. Words may come as a stream
(an online segmenter's: :mod:`~spcoa_jax.speech.online_segment`), whose vocabulary grows: V,
the Dirichlets' dimension, is then the number of words known at the step (traced), and the
tables are widened, doubling, when the words outgrow them. ``words="all"`` keeps only
the all-concept pattern: the paper's word model. A step reports the particle of the highest
collapsed joint (:func:`log_joint`), as batch selection picks a chain.

Position uncertainty: an event's position may be a cloud of M weighted poses (the localizer's
particles at the teaching time) instead of a point. The pose is then one more index of the
event, m_t, with prior q_tm (the cloud's weights), drawn jointly with i_t:
p(m, i = k | C = l, ·) ∝ q_m (n_lk + α/K) p(x_m | x of k), as SpCoSLAM gives each particle a
pose of its own. A point is a cloud of one pose.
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
from kernels.samplers import gumbels, log_gamma
from spcoa_jax.concepts.hyper import (
    ABSENT_LOG_W,
    Counts,
    Hyper,
    Theta,
    log_niw_evidence_per_k,
    sample_theta,
)
from spcoa_jax.concepts.hyperprior import BETA_BG_GRID, HyperPrior
from spcoa_jax.concepts.switch import background_given_counts
from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.online_segment import SWEEPS as SEGMENT_SWEEPS
from spcoa_jax.speech.syllables import S as SYLLABLES

WORD_MODELS = ("templates", "all")
PARTICLES, LAG, SWEEPS, ESS = 100, 10, 2, 0.5
"""The defaults of :class:`OnlineSettings` (chosen on development data: docs/log.md)."""
ONLINE_HYPER = Hyper()
"""The online learner's hyper-parameters (β0, V0 and β_bg where :data:`GRIDS` gives no grid)."""
GRIDS = (HyperPrior().beta0, HyperPrior().V0, BETA_BG_GRID)
"""The uniform hyper-priors of (β0, v with V0 = v·I, β_bg): batch learning's grids
(``experiments.learning.model_spec``); None keeps :data:`ONLINE_HYPER`'s value."""
MAX_TOKENS = 10
"""The most word tokens an utterance may have: its switch patterns (2^T) are enumerated."""
STREAM_WIDTH, STREAM_TOKENS = 256, 8
"""A word stream's first table width (words) and tokens an utterance: widened (doubled,
tokens up to :data:`MAX_TOKENS`) when outgrown, each time a recompile of the step."""
UNSEEN = -1
"""C, i and g of an event not yet heard (its one-hot rows are zero: it counts nowhere)."""
INSERT, RESAMPLE, REJUVENATE, HYPER = range(4)
"""fold_in numbers of a step's draws."""


class OnlineSettings(NamedTuple):
    """R particles, the rejuvenation window (the last ``lag`` events; 0: none) and its Gibbs
    sweeps, the ESS fraction below which the particles are resampled, the word model, the
    hyper-priors' grids, and (words from lattices) the online segmenter's sweeps over the same
    window (:class:`~spcoa_jax.speech.online_segment.OnlineSegmenter`)."""

    particles: int = PARTICLES
    lag: int = LAG
    sweeps: int = SWEEPS
    ess: float = ESS
    words: str = "templates"
    grids: tuple = GRIDS
    segment_sweeps: int = SEGMENT_SWEEPS  # lattice words: sweeps of the segmenter over the lag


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
    n_sl: jax.Array   # [SYLLABLES, L] syllable features per (syllable, concept)
    n_ls: jax.Array   # [L] syllable features per concept
    lq: jax.Array     # [] Σ log q of the poses the events are at (0 for points)


class Particles(NamedTuple):
    """R particles (every field has a leading axis R)."""

    C: jax.Array      # [R, N] concept of each event (UNSEEN before it is heard)
    i: jax.Array      # [R, N] position distribution
    g: jax.Array      # [R, N] sentence template
    s: jax.Array      # [R, N, T] 1 where a token is a concept word
    m: jax.Array      # [R, N] the pose of its cloud each event is at (0 for a point)
    stats: Stats
    log_w: jax.Array  # [R] normalized log weights
    h: jax.Array      # [R, 3] each particle's (β0, v, β_bg), V0 = v·I


class Events(NamedTuple):
    """The teaching events in their order: positions about a centre, words as tokens."""

    x: jax.Array       # [N, M, D] each event's poses (a cloud; M = 1: a point) − centre
    log_q: jax.Array   # [N, M] their log weights (each event's sum to 1)
    tokens: jax.Array  # [N, T] word index of each token (0 where padded)
    mask: jax.Array    # [N, T] 1 for a real token
    centre: jax.Array  # [D] the first event's position (a fixed frame: the model is unchanged)
    syllables: jax.Array      # [N, F] syllable features (of the utterance's best path)
    syllable_mask: jax.Array  # [N, F] 1 for a real one (all 0: no features)

    def event(self, t):
        """Event t's (poses, their log weights, tokens, mask, syllables, syllable mask)."""
        return (self.x[t], self.log_q[t], self.tokens[t], self.mask[t], self.syllables[t],
                self.syllable_mask[t])


def token_row(counts, t: int, T: int | None = None):
    """Event t's word counts [V] as (tokens, mask) [T] (T: as many as it has), refused unless
    whole counts of at most :data:`MAX_TOKENS` tokens."""
    counts = np.asarray(counts)
    if np.any(counts != np.round(counts)) or np.any(counts < 0):
        raise SpcoaError("the online learner takes whole word counts (transcribed or segmented "
                         f"words), not weighted ones (utterance {t})", key="O")
    row = np.repeat(np.arange(counts.shape[0]), counts.astype(int))
    if row.size > MAX_TOKENS:
        raise SpcoaError(f"utterance {t} has {row.size} word tokens; the online learner "
                         f"enumerates each utterance's switch patterns and takes at most "
                         f"{MAX_TOKENS}", key="O")
    T = max(1, row.size) if T is None else T
    tokens, mask = np.zeros(T, np.int32), np.zeros(T, np.float32)
    tokens[:row.size], mask[:row.size] = row, 1.0
    return tokens, mask


def max_tokens(O) -> int:
    """The most tokens an utterance of word counts O [N, V] has (each checked: token_row)."""
    return max(len(token_row(o, t)[0]) for t, o in enumerate(np.asarray(O)))


def syllable_rows(syllables, N: int):
    """Each event's syllable features (``syllables``: N sequences of syllable ids, or None) as
    ids and mask [N, F]."""
    rows = [np.asarray(r, np.int32) for r in (syllables or [()] * N)]
    if len(rows) != N:
        raise SpcoaError(f"{len(rows)} syllable sequences for {N} events", key="syllables")
    if any(np.any((r < 0) | (r >= SYLLABLES)) for r in rows):
        raise SpcoaError(f"syllable ids must lie in 0..{SYLLABLES - 1}", key="syllables")
    F = max(1, max(r.size for r in rows))  # one masked slot where none: shapes stay non-empty
    ids, mask = np.zeros((N, F), np.int32), np.zeros((N, F), np.float32)
    for t, r in enumerate(rows):
        ids[t, :r.size], mask[t, :r.size] = r, 1.0
    return jnp.asarray(ids), jnp.asarray(mask)


def poses(x, clouds=None):
    """(poses [N, M, D] − centre, log weights [N, M], centre [D]) of positions x [N, D], or of
    ``clouds``: (points [N, M, D], weights [N, M] or None for equal ones), each event's M
    poses (the localizer's particles at its teaching time). The centre is x's first row."""
    x = np.asarray(x, np.float32)
    if clouds is None:
        return x[:, None, :] - x[0], np.zeros((len(x), 1), np.float32), x[0]
    points, weights = clouds
    points = np.asarray(points, np.float32)
    if points.ndim != 3 or points.shape[0] != len(x) or points.shape[2] != x.shape[1]:
        raise SpcoaError(f"expected clouds of shape [{len(x)} events, M poses, {x.shape[1]}], "
                         f"got {list(points.shape)}", key="clouds")
    weights = (np.ones(points.shape[:2]) if weights is None else np.asarray(weights, np.float64))
    if weights.shape != points.shape[:2] or not np.all(np.isfinite(weights)) \
            or np.any(weights <= 0) or not np.all(np.isfinite(points)):
        raise SpcoaError(f"expected finite poses and positive weights [{len(x)}, "
                         f"{points.shape[1]}], got weights of shape {list(weights.shape)}",
                         key="clouds")
    log_q = np.log(weights / weights.sum(1, keepdims=True)).astype(np.float32)
    return points - x[0], log_q, x[0]


def events(x, O, syllables=None, clouds=None) -> Events:
    """Events of positions x [N, D] (or their ``clouds``: :func:`poses`), word counts O [N, V]
    (integer counts: one token each) and optional syllable features (N sequences of syllable
    ids: each utterance's best path)."""
    O = np.asarray(O)
    T = max_tokens(O)
    tokens, mask = map(np.stack, zip(*(token_row(o, t, T) for t, o in enumerate(O))))
    xs, log_q, centre = poses(x, clouds)
    return Events(jnp.asarray(xs), jnp.asarray(log_q), jnp.asarray(tokens), jnp.asarray(mask),
                  jnp.asarray(centre), *syllable_rows(syllables, len(O)))


def empty_particles(key, R: int, ev: Events, V: int, hyper: Hyper,
                    grids: tuple = GRIDS) -> Particles:
    """R particles before the first event, their word tables V wide: no index set, each
    hyper-parameter with a grid drawn from its uniform prior (the others at ``hyper``'s
    values)."""
    L, K, G = hyper.L, hyper.K, hyper.G
    (N, T), D = ev.tokens.shape, ev.x.shape[2]
    z = jnp.zeros
    stats = Stats(z((R, L)), z((R, K, L)), z((R, V, L)), z((R, L)), z((R, V, G)), z((R, G)),
                  z((R, G)), z((R, 2)), z((R, K)), z((R, K, D)), z((R, K, D, D)),
                  z((R, SYLLABLES, L)), z((R, L)), z((R,)))
    unseen = jnp.full((R, N), UNSEEN, jnp.int32)
    fixed = (hyper.beta0, hyper.V0[0][0], hyper.beta_bg)
    h = jnp.stack([jnp.full(R, v, jnp.float32) if grid is None else
                   jnp.asarray(grid, jnp.float32)[jax.random.randint(k, (R,), 0, len(grid))]
                   for v, grid, k in zip(fixed, grids, jax.random.split(key, 3))], axis=1)
    return Particles(unseen, unseen, unseen, z((R, N, T)), jnp.zeros((R, N), jnp.int32), stats,
                     jnp.full(R, -np.log(R), jnp.float32), h)


def at_values(hyper: Hyper, h) -> Hyper:
    """``hyper`` with a particle's (β0, v, β_bg) ``h`` [3] (traced values)."""
    D = len(hyper.V0)
    return hyper._replace(beta0=h[0], V0=h[1] * jnp.eye(D), beta_bg=h[2])


def patterns(T: int) -> jax.Array:
    """[2^T, T] every switch pattern of T tokens (1: concept word)."""
    return jnp.asarray(list(itertools.product((0.0, 1.0), repeat=T)), jnp.float32)


def _add(s: Stats, event, l, k, g, switch, m, sign) -> Stats:
    """``s`` with one event (``Events.event``: poses, tokens, syllable features) at pose m and
    its tokens' switches at (l, k, g) added (sign 1) or removed (−1); an UNSEEN event changes
    nothing. Syllable features always count with the concept."""
    xs, log_q, tokens, mask, syl, syl_mask = event
    x = xs[m]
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
                 s.sxx_k + w * ok[:, None, None] * jnp.outer(x, x),
                 s.n_sl.at[syl].add(w * syl_mask[:, None] * ol[None, :]),
                 s.n_ls + w * jnp.sum(syl_mask) * ol,
                 s.lq + jnp.where(w != 0, w * log_q[m], 0.0))


def _niw(s: Stats, centre) -> Counts:
    """The positions' counts as :class:`~spcoa_jax.concepts.hyper.Counts` (the rest unread)."""
    return Counts(s.n_l, s.n_kl.T, None, s.n_k, s.sx_k, s.sxx_k, centre)


def _urn(table, total, tokens, part, mask, prior: float, V):
    """[P, M] log Π_n (table[w_n] + prior + earlier like tokens) / (total + V prior + earlier
    tokens) over the tokens of each pattern's ``part`` [P, T] (its concept or background
    tokens), for each of M urns (``table`` [V, M], ``total`` [M]): a Pólya urn's sequential
    predictive, the Dirichlet–multinomial of the tokens in order.

    No log over [P, T, M] (the hot spot: P = 2^T patterns): a numerator takes one of T values
    per token and urn (the like tokens before it in its part: 0 .. T − 1), the denominators of
    a pattern's k tokens are always the first k, so both are looked up in tables of T logs."""
    T = tokens.shape[0]
    before = jnp.tril(jnp.ones((T, T)), -1)                        # [n, m]: m before n
    like = before * (tokens[:, None] == tokens[None, :])
    taken = part * mask                                            # [P, T]
    same = (taken @ like.T).astype(jnp.int32)                      # [P, T]
    j = jnp.arange(T, dtype=jnp.float32)
    num = jnp.log(table[tokens][:, None, :] + prior + j[None, :, None])  # [n, same, M]

    def repeats():  # a word said twice: its later tokens' numerators count its earlier ones
        at = jnp.take_along_axis(num, same.T[:, :, None], axis=1) - num[:, :1, :]  # [T, P, M]
        return jnp.einsum("pt,tpm->pm", taken, at)

    no_repeat = taken @ num[:, 0, :]                               # every like count 0
    words = no_repeat + jax.lax.cond(jnp.any(like > 0), repeats,
                                     lambda: jnp.zeros_like(no_repeat))
    den = jnp.cumsum(jnp.log(total[None, :] + V * prior + j[:, None]), axis=0)   # [k, M]
    den = jnp.concatenate([jnp.zeros_like(den[:1]), den])[jnp.sum(taken, 1).astype(jnp.int32)]
    return words - den


class Conditional(NamedTuple):
    """An event's conditional given the other events' indices, factored: given the switch
    pattern p the concept and the template are independent, so (C, g, p) needs no [L, G, P]
    table. Each term is up to a constant shared by every particle."""

    concept: jax.Array   # [P, L] log p(C = l, its words under p, x | ·), i_t summed out
    template: jax.Array  # [P, G] log p(g, its words under p | ·)
    pattern: jax.Array   # [P] log p(p, x, O | ·), C and g summed out (−inf: not a pattern)
    spots: jax.Array     # [M, K, L] log p(pose m, i = k | C = l, x, ·)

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
    xs, log_q, tokens, mask, syl, syl_mask = ev.event(t)
    c = _niw(s, ev.centre)
    base = log_niw_evidence_per_k(c, hyper)

    def position(x):  # [K] log p(x | the events of each k)
        with_x = c._replace(n_k=c.n_k + 1.0, sx_k=c.sx_k + x, sxx_k=c.sxx_k + jnp.outer(x, x))
        return log_niw_evidence_per_k(with_x, hyper) - base

    spots = (log_q[:, None, None] + jnp.log(s.n_kl + hyper.alpha / hyper.K)[None]
             + jax.vmap(position)(xs)[:, :, None])                                  # [M, K, L]
    concept = (jnp.log(s.n_l + hyper.gamma / hyper.L) - jnp.log(s.n_l + hyper.alpha)
               + jax.nn.logsumexp(spots, axis=(0, 1))                               # [L]
               + _urn(s.n_sl, s.n_ls, syl, jnp.ones((1, syl.shape[0])), syl_mask,
                      hyper.beta0, SYLLABLES)[0])                                  # features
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
                       spots - jax.nn.logsumexp(spots, axis=(0, 1)))


def _draw(key, s: Stats, ev: Events, t, hyper: Hyper, V: int, pats):
    """(l, k, g, switches, pose, log predictive) of event t drawn from its conditional: the
    pattern, then the concept and the template given it, then the pose and spot given the
    concept."""
    cond = log_conditional(s, ev, t, hyper, V, pats)
    (P, L), G, (M, K) = cond.concept.shape, cond.template.shape[1], cond.spots.shape[:2]
    noise = gumbels(key, (P + L + G + M * K,))
    p = jnp.argmax(cond.pattern + noise[:P])
    l = jnp.argmax(cond.concept[p] + noise[P:P + L]).astype(jnp.int32)
    g = jnp.argmax(cond.template[p] + noise[P + L:P + L + G]).astype(jnp.int32)
    mk = jnp.argmax(cond.spots[:, :, l].reshape(-1) + noise[P + L + G:]).astype(jnp.int32)
    return l, mk % K, g, pats[p], mk // K, cond.log_predictive


def _set(C, i, g, sw, m, t, l, k, gg, switch, pose):
    return (C.at[t].set(l), i.at[t].set(k), g.at[t].set(gg), sw.at[t].set(switch),
            m.at[t].set(pose))


def _insert(key, C, i, g, sw, m, s: Stats, h, ev: Events, t, hyper: Hyper, V: int, pats):
    """Event t drawn from its conditional (the optimal proposal): (C, i, g, s, m, stats, log
    predictive)."""
    l, k, gg, switch, pose, log_pred = _draw(key, s, ev, t, at_values(hyper, h), V, pats)
    s = _add(s, ev.event(t), l, k, gg, switch, pose, 1.0)
    return (*_set(C, i, g, sw, m, t, l, k, gg, switch, pose), s, log_pred)


def _rejuvenate(key, C, i, g, sw, m, s: Stats, h, ev: Events, t, hyper: Hyper, V: int, pats,
                lag: int, sweeps: int):
    """``sweeps`` Gibbs sweeps over events t − lag + 1 .. t (those ≥ 0), in order: each event's
    counts removed, its indices drawn from the conditional, its counts added back."""
    order = jnp.tile(t - lag + 1 + jnp.arange(lag), sweeps)
    hyper = at_values(hyper, h)

    def _one(carry, kj):
        C, i, g, sw, m, s = carry
        key, j = kj
        live, j = j >= 0, jnp.maximum(j, 0)
        event = ev.event(j)
        rest = _add(s, event, C[j], i[j], g[j], sw[j], m[j], -1.0)
        l, k, gg, switch, pose, _ = _draw(key, rest, ev, j, hyper, V, pats)
        l, k, gg, pose = (jnp.where(live, a, b) for a, b in
                          ((l, C[j]), (k, i[j]), (gg, g[j]), (pose, m[j])))
        switch = jnp.where(live, switch, sw[j])
        s = _add(rest, event, l, k, gg, switch, pose, 1.0)
        return (*_set(C, i, g, sw, m, j, l, k, gg, switch, pose), s), None

    keys = jax.random.split(key, order.shape[0])
    return jax.lax.scan(_one, (C, i, g, sw, m, s), (keys, order))[0]


def word_patterns(T: int, words: str) -> jax.Array:
    """The switch patterns the word model allows: all of them, or (``"all"``, the paper's
    model) only every token a concept word."""
    if words not in WORD_MODELS:
        raise SpcoaError(f"word model {words!r}, expected one of {', '.join(WORD_MODELS)}",
                         key="words")
    return patterns(T) if words == "templates" else jnp.ones((1, T), jnp.float32)


def _draw_values(key, s: Stats, h, hyper: Hyper, V: int, centre, grids: tuple):
    """Each hyper-parameter with a grid drawn in turn from its conditional given the counts and
    the others: at each grid value the terms of the collapsed joint it enters (its prior is
    uniform; the other terms cancel)."""
    for j, grid in enumerate(grids):
        if grid is None:
            continue
        values = jnp.asarray(grid, jnp.float32)
        term = _TERM_OF_VALUE[j]
        lj = jax.vmap(lambda v: term(s, at_values(hyper, h.at[j].set(v)), V, centre))(values)
        pick = jnp.argmax(lj + gumbels(jax.random.fold_in(key, j), lj.shape))
        h = h.at[j].set(values[pick])
    return h


@partial(jax.jit, static_argnames=("hyper", "settings"))
def online_step(key, p: Particles, ev: Events, t, *, hyper: Hyper, settings: OnlineSettings,
                V):
    """Event ``t`` into the particles: insert (and reweight), resample if the ESS is low,
    rejuvenate the indices of the last events and the hyper-parameters. ``V``: the words known
    (the Dirichlets' dimension; traced, so a vocabulary that grows does not recompile). Returns
    the particles and whether they were resampled."""
    R = p.C.shape[0]
    pats = word_patterns(ev.tokens.shape[1], settings.words)
    keys = jax.random.split(jax.random.fold_in(key, INSERT), R)
    *idx, s, log_pred = jax.vmap(_insert, in_axes=(0,) * 8 + (None,) * 5)(
        keys, p.C, p.i, p.g, p.s, p.m, p.stats, p.h, ev, t, hyper, V, pats)
    log_w = p.log_w + log_pred
    log_w = log_w - jax.nn.logsumexp(log_w)
    resample = 1.0 / jnp.sum(jnp.exp(2.0 * log_w)) < settings.ess * R
    pick = jnp.where(resample, systematic(jax.random.fold_in(key, RESAMPLE), log_w, R),
                     jnp.arange(R))
    idx, s, h = jax.tree.map(lambda a: a[pick], (idx, s, p.h))
    log_w = jnp.where(resample, -jnp.log(jnp.float32(R)), log_w)
    if settings.lag and settings.sweeps:
        keys = jax.random.split(jax.random.fold_in(key, REJUVENATE), R)
        *idx, s = jax.vmap(_rejuvenate, in_axes=(0,) * 8 + (None,) * 7)(
            keys, *idx, s, h, ev, t, hyper, V, pats, settings.lag, settings.sweeps)
    keys = jax.random.split(jax.random.fold_in(key, HYPER), R)
    h = jax.vmap(_draw_values, in_axes=(0, 0, 0) + (None,) * 4)(
        keys, s, h, hyper, V, ev.centre, settings.grids)
    return Particles(*idx, s, log_w, h), resample


def _dm(n, a, axis=-1, m=None):
    """log DirMult of ordered draws with counts n, prior a each, over m outcomes (a word
    table's m is V, the words known, not its width)."""
    m = n.shape[axis] if m is None else m
    return (gammaln(m * a) - gammaln(m * a + n.sum(axis))
            + jnp.sum(gammaln(n + a) - gammaln(a), axis=axis))


def _words_term(s: Stats, hyper: Hyper, V, centre):
    return (jnp.sum(_dm(s.n_vl, hyper.beta0, axis=0, m=V))
            + jnp.sum(_dm(s.n_sl, hyper.beta0, axis=0)))


def _positions_term(s: Stats, hyper: Hyper, V, centre):
    return jnp.sum(log_niw_evidence_per_k(_niw(s, centre), hyper))


def _background_term(s: Stats, hyper: Hyper, V, centre):
    return jnp.sum(_dm(s.m_vg, hyper.beta_bg, axis=0, m=V))


_TERM_OF_VALUE = (_words_term, _positions_term, _background_term)
"""The joint's terms that (β0, v, β_bg) enter: all a value's grid conditional needs."""


def log_joint(s: Stats, hyper: Hyper, V: int, centre):
    """log p(x, tokens, C, i, g, s | h) of the events a particle has heard, Θ integrated out:
    the Dirichlet–multinomials of the concepts, spots, templates, concept and background words
    (tokens in order), syllable features and switches, the positions' NIW evidence, and the
    log weights of the poses the events are at."""
    L, K, G = hyper.L, hyper.K, hyper.G
    a, b = hyper.lambda_a, hyper.lambda_b
    return (_dm(s.n_l, hyper.gamma / L) + jnp.sum(_dm(s.n_kl, hyper.alpha / K, axis=0))
            + _dm(s.u_g, hyper.eta / G)
            + gammaln(a + b) - gammaln(a) - gammaln(b) + gammaln(a + s.S[0]) + gammaln(b + s.S[1])
            - gammaln(a + b + s.S.sum())
            + sum(term(s, hyper, V, centre) for term in _TERM_OF_VALUE) + s.lq)


@partial(jax.jit, static_argnames=("hyper",))
def particle_joints(p: Particles, centre, *, hyper: Hyper, V):
    """[R] :func:`log_joint` of each particle at its hyper-parameters."""
    return jax.vmap(lambda s, h: log_joint(s, at_values(hyper, h), V, centre))(p.stats, p.h)


def posterior_log_W(s: Stats, beta0, V: int | None = None):
    """[L, V] log E[W_l | the particle's concept tokens]: (n_lv + β0) / (n_l + V β0), over the
    first V words of the tables (default: all)."""
    V = s.n_vl.shape[0] if V is None else V
    return jnp.log((s.n_vl[:V].T + beta0) / (s.n_lw[:, None] + V * beta0))


def particle_theta(key, s: Stats, h, hyper: Hyper, V: int, centre, features=()) -> Theta:
    """Θ ~ p(Θ | a particle's indices, switches and data) at its hyper-parameters ``h``: W, μ,
    Σ, φ, π as batch learning draws them given the indices (eqs. 15–20, ``sample_theta``), and
    the background words W_0 = Σ_g ρ_g ψ_g and λ given the switches (``sample_background``):
    the Θ that concept-aided localization reads, over the first V words and then the syllable
    features ``features`` (syllable ids: log W's columns after the words hold each concept's
    syllable distribution there, so p(O_t | l) is the words' times the features'; W_0 puts no
    mass on them, as features are never background)."""
    hyper = at_values(hyper, h)
    k_theta, k_background, k_features = jax.random.split(key, 3)
    c = Counts(s.n_l, s.n_kl.T, s.n_vl[:V].T, s.n_k, s.sx_k, s.sxx_k, centre)
    theta, _ = sample_theta(k_theta, c, hyper)
    log_W0, log_lambda = background_given_counts(k_background, s.m_vg[:V].T, s.u_g, s.S[0],
                                                 hyper)
    if len(features):
        log_F = log_gamma(k_features, hyper.beta0 + s.n_sl.T)                 # [L, SYLLABLES]
        log_F = (log_F - jax.nn.logsumexp(log_F, axis=1, keepdims=True))[:, np.asarray(features)]
        theta = theta._replace(log_W=jnp.concatenate([theta.log_W, log_F], axis=1))
        log_W0 = jnp.concatenate([log_W0, jnp.full(len(features), ABSENT_LOG_W)])
    return theta._replace(log_W0=log_W0, log_lambda=log_lambda)


class OnlineResult(NamedTuple):
    """The final particles, the selected particle (``best``) and its indices, per step the
    selected particle's concepts, the step's seconds (the first includes compiling) and whether
    the particles were resampled, and the words heard."""

    particles: Particles
    best: int
    C: np.ndarray        # [N]
    i: np.ndarray        # [N]
    C_steps: list        # per step t, C_{1:t} of the particle selected after it
    seconds: list
    resampled: list
    O: np.ndarray        # [N, V] the words heard (V: all the words known at the end)
    m: np.ndarray        # [N] the pose of each event's cloud the selected particle chose
    centre: np.ndarray   # [D] the frame of the particles' position sums (particle_theta's)


def widened(p: Particles, ev: Events, V: int, T: int) -> tuple[Particles, Events]:
    """The particles' word tables V wide and the events' (and switches') T tokens wide: room
    for the words and tokens a stream brings (zero padding counts nowhere)."""
    def pad(a, axis, to):
        return jnp.pad(a, [(0, to - a.shape[axis] if d == axis else 0) for d in range(a.ndim)])

    stats = p.stats._replace(n_vl=pad(p.stats.n_vl, 1, V), m_vg=pad(p.stats.m_vg, 1, V))
    return (p._replace(s=pad(p.s, 2, T), stats=stats),
            ev._replace(tokens=pad(ev.tokens, 1, T), mask=pad(ev.mask, 1, T)))


def learn_online(key, x, words, hyper: Hyper = ONLINE_HYPER,
                 settings: OnlineSettings = OnlineSettings(), on_step=None,
                 syllables=None, clouds=None) -> OnlineResult:
    """The events (positions x [N, D] in teaching order) through the filter. ``words``: their
    whole word counts O [N, V], or a stream ``words(t)`` → event t's counts over the words
    known by then (their number V_t may grow; an online segmenter's ``hear``). Widening the
    tables for a stream's new words or longer utterances recompiles the step (doubling: a few
    times in a run). ``syllables``: each event's syllable features (its utterance's best path,
    syllable ids; event t's read at step t), or None. ``clouds``: each event's poses and their
    weights instead of the point x_t (:func:`poses`). ``on_step(t, C_{1:t})`` is called after
    each step. Event t draws from
    ``fold_in(key, t)``, the particles' start (their hyper-parameters) from ``fold_in(key, N)``."""
    x = np.asarray(x, np.float32)
    N = x.shape[0]
    if callable(words):  # room from the start for most streams: each widening recompiles
        hear, width, T = words, STREAM_WIDTH, STREAM_TOKENS
    else:
        O = np.asarray(words)
        hear, width, T = (lambda t: O[t]), O.shape[1], max_tokens(O)
    xs, log_q, centre = poses(x, clouds)
    ev = Events(jnp.asarray(xs), jnp.asarray(log_q), jnp.zeros((N, T), jnp.int32),
                jnp.zeros((N, T), jnp.float32), jnp.asarray(centre), *syllable_rows(syllables, N))
    p = empty_particles(jax.random.fold_in(key, N), settings.particles, ev, width, hyper,
                        settings.grids)
    C_steps, seconds, resampled, rows = [], [], [], []
    for t in range(N):  # the events arrive one at a time: the loop is time itself
        start = time.perf_counter()
        counts = np.asarray(hear(t))
        tokens, mask = token_row(counts, t)
        if counts.shape[0] > width or tokens.size > T:
            width = width if counts.shape[0] <= width else 2 * counts.shape[0]
            T = T if tokens.size <= T else MAX_TOKENS
            p, ev = widened(p, ev, width, T)
        tokens, mask = token_row(counts, t, T)
        ev = ev._replace(tokens=ev.tokens.at[t].set(tokens), mask=ev.mask.at[t].set(mask))
        V = counts.shape[0]
        p, r = online_step(jax.random.fold_in(key, t), p, ev, t, hyper=hyper,
                           settings=settings, V=V)
        best = int(jnp.argmax(particle_joints(p, ev.centre, hyper=hyper, V=V)))
        C = np.asarray(p.C[best, :t + 1])
        seconds.append(time.perf_counter() - start)
        C_steps.append(C)
        resampled.append(bool(r))
        rows.append(counts)
        if on_step is not None:
            on_step(t, C)
    O = np.stack([np.pad(c, (0, V - c.shape[0])) for c in rows]).astype(np.float32)
    return OnlineResult(p, best, C_steps[-1], np.asarray(p.i[best]), C_steps, seconds,
                        resampled, O, np.asarray(p.m[best]), np.asarray(centre))
