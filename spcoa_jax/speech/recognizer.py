"""A simulated syllable recognizer: the stand-in for Julius and a microphone.

A noise channel first decides what was heard (a syllable is lost with ``p_del``, one is
inserted after it with ``p_ins``). For each heard syllable the lattice offers ``K`` competing
arcs: the heard syllable itself (absent with ``p_miss``: the recognizer never considered it)
and phonetic confusions, plus alternatives that change the path's length: a skip arc that
merges two syllables into one, and a detour through an extra syllable. Arc scores are log
posteriors over the arcs leaving a node; the heard syllable earns ``margin`` and every arc a
Gumbel draw of scale ``temperature``, so the 1-best (Viterbi) path errs more than the lattice's
best path. Then, like a real word graph, every node but the start is held at ``alignments``
nearby times (``align``): each arc joins a copy of its source to the same copy of its
destination, or to another (``p_cross``), plus one more with ``p_extra``, its score moved by the
destination copy's ``jitter``; and, as Julius's are, the scores are not normalized (``offset``
per arc). A word graph whose dictionary holds words also has arcs of several syllables, inside
which no word of the learner's may break: with ``p_join`` an arc and the best-scoring arc after
it are also offered as one arc of both syllables (before the copies are made). Calibrated on
Julius (``albertB``): see ``channel``.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from kernels.samplers import gumbel_of
from spcoa_jax.host_rng import host_rng
from spcoa_jax.speech.lattice import Arc, Lattice, LatticeBatch, best_path, from_arcs, unstack
from spcoa_jax.speech.syllables import PHONEMES, VOWELS, S

K = 3
"""Competing arcs per heard syllable."""


class Channel(NamedTuple):
    """Noise channel parameters (probabilities per syllable, scores in nats)."""
    p_del: float        # heard nothing of a spoken syllable
    p_ins: float        # heard a syllable nobody spoke
    p_miss: float       # the lattice lacks the heard syllable
    p_alt: float        # each further confusion arc is present
    p_skip: float       # an arc merging two heard syllables into one is present
    p_detour: float     # a path through one extra syllable is present
    margin: float       # score advantage of the heard syllable
    temperature: float  # Gumbel scale of the arc scores
    alignments: int = 1     # copies of each node (times a word graph holds a boundary at)
    p_cross: float = 0.0    # an arc leads to another copy of its destination than its source's
    p_extra: float = 0.0    # an arc also leads to one more copy
    jitter: float = 0.0     # sd of a destination copy's score shift
    offset: float = 0.0     # added to every arc score (a recognizer's scores are not normalized)
    p_join: float = 0.0     # an arc and the best arc after it are also one arc of two syllables


def channel(noise: float = 1.0) -> Channel:
    """The calibrated default, with every error rate scaled by ``noise`` (1 = Julius-like).

    At ``noise=1`` the lattices look like Julius's of the albert-B dev folder
    (``spcoa segment --stats``): their best path errs on 18 % of the syllables, their Viterbi
    path on 30 %; they hold ~7.5 nodes and ~17 syllable arcs per spoken syllable, a third of
    those inside an arc of two syllables (Julius: a third, inside its dictionary's words), and
    their arc scores have Julius's median; their 95th percentile is higher (6.6 against 4.6: a
    joined arc carries both syllables' score). History: docs/log.md.
    """
    p = lambda x: float(np.clip(x * noise, 0.0, 0.95))
    return Channel(p_del=p(0.07), p_ins=p(0.0), p_miss=p(0.105), p_alt=p(0.6), p_skip=p(0.15),
                   p_detour=p(0.15), margin=3.4 / max(noise, 1e-3), temperature=1.0,
                   alignments=5, p_cross=0.3, p_extra=0.15, jitter=1.0, offset=3.6, p_join=0.28)


_ONSET_GROUPS = ("k g ky gy", "s z sh j ch ts", "t d ch ts n r", "m n N ny my", "b p m f h w by py my hy",
                 "_ y w", "r d ry", "k ky", "g gy", "n ny", "h hy", "b by", "p py", "m my", "r ry", "d dy")


def _onset(s: int) -> str:
    ph = PHONEMES[s]
    return "_" if len(ph) == 1 and ph[0] in VOWELS else ph[0]


def confusion_matrix(consonant_cost: float = 2.0, vowel_cost: float = 3.0) -> np.ndarray:
    """[S, S] P(recognized t | heard s), t != s: cost by onset (same / related / other) and vowel.

    Related onsets share place or manner (k~g, m~b, s~sh, a bare vowel ~ y-glide); the costs
    are set so ~70 % of substitutions keep the vowel, as Julius's do on albertB.
    """
    groups = [set(g.split()) for g in _ONSET_GROUPS]
    on = [_onset(s) for s in range(S)]
    vw = [PHONEMES[s][-1] if PHONEMES[s][-1] in VOWELS else None for s in range(S)]
    cost = np.zeros((S, S))
    for a in range(S):
        for b in range(S):
            dc = 0 if on[a] == on[b] else (1 if any(on[a] in g and on[b] in g for g in groups) else 2)
            dv = 0 if vw[a] == vw[b] else (1 if vw[a] and vw[b] else 2)
            cost[a, b] = consonant_cost * dc + vowel_cost * dv
    w = np.exp(-cost)
    np.fill_diagonal(w, 0.0)
    return w / w.sum(1, keepdims=True)


class Recognition(NamedTuple):
    """What the recognizer returns per utterance."""
    lattices: list[Lattice]
    one_best: list[list[int]]
    batch: LatticeBatch  # the noise channel's lattices, padded, before ``align`` adds the copies


_DRAWS = 3 + (K + 4) + (K + 2) + (K + 2) * S
"""Uniforms per heard slot: spoken-slot events, heard-slot events, score and label Gumbels."""


def _gumbel(u):
    return gumbel_of(jnp.clip(u, 1e-12, 1.0 - 1e-7))


def _simulate(draws, syl, length, log_conf, ch: Channel, n_heard: int):
    """One utterance: spoken syllables [L] (first ``length`` valid), uniforms [n_heard, _DRAWS]
    -> lattice arrays. All randomness comes in ``draws``: one threefry call for the whole batch
    compiles in a fraction of the time of one per variable."""
    L = syl.shape[0]
    u_spoken = draws[:L, :3]
    u = draws[:, 3:K + 7]
    g_score = ch.temperature * _gumbel(draws[:, K + 7:2 * K + 9])
    g_label = _gumbel(draws[:, 2 * K + 9:]).reshape(n_heard, K + 2, S)
    valid = jnp.arange(L) < length
    kept = valid & (u_spoken[:, 0] >= ch.p_del)
    inserted = valid & (u_spoken[:, 1] < ch.p_ins)
    noise_syl = jnp.minimum((u_spoken[:, 2] * S).astype(jnp.int32), S - 1)
    grid = jnp.stack([syl, noise_syl], 1).reshape(-1)
    mask = jnp.stack([kept, inserted], 1).reshape(-1)
    order = jnp.argsort(~mask, stable=True)[:n_heard]
    heard = grid[order]
    m = jnp.minimum(mask.sum(), n_heard)
    on = jnp.arange(n_heard) < m
    # K competing arcs per heard syllable: the first is the heard one unless missed
    drawn = jnp.argmax(log_conf[heard][:, None, :] + g_label, axis=-1)  # [n_heard, K + 2]
    conf = drawn[:, :K]
    missed = u[:, 0] < ch.p_miss
    labels = conf.at[:, 0].set(jnp.where(missed, conf[:, 0], heard))
    present = jnp.concatenate([on[:, None], on[:, None] & (u[:, 1:K] < ch.p_alt)], 1)
    logits = ch.margin * (labels == heard[:, None]) + g_score[:, :K]
    skip_on = on & (jnp.arange(n_heard) + 1 < m) & (u[:, K] < ch.p_skip)
    nxt = jnp.roll(heard, -1)
    skip_label = jnp.where(u[:, K + 1] < 0.5, heard, nxt)
    skip_logit = g_score[:, K]
    det_on = on & (u[:, K + 2] < ch.p_detour)
    det_label = drawn[:, K:].at[:, 0].set(labels[:, 0])
    det_logit = g_score[:, K + 1]
    # the arcs leaving slot node 2j compete: their scores are log posteriors
    all_logits = jnp.concatenate([logits, skip_logit[:, None], det_logit[:, None]], 1)
    all_on = jnp.concatenate([present, skip_on[:, None], det_on[:, None]], 1)
    score = jax.nn.log_softmax(jnp.where(all_on, all_logits, -jnp.inf), axis=1)
    score = jnp.where(all_on, score, -jnp.inf)
    j2 = 2 * jnp.arange(n_heard)
    src = jnp.concatenate([jnp.repeat(j2[:, None], K + 2, 1), (j2 + 1)[:, None]], 1)
    dst = jnp.concatenate([jnp.repeat((j2 + 2)[:, None], K, 1), (j2 + 4)[:, None], (j2 + 1)[:, None],
                           (j2 + 2)[:, None]], 1)
    label = jnp.concatenate([labels, skip_label[:, None], det_label], 1)
    score = jnp.concatenate([score, jnp.where(det_on, 0.0, -jnp.inf)[:, None]], 1)
    final = jnp.where(jnp.arange(2 * n_heard + 3) == 2 * m, 0.0, -jnp.inf)
    return (src.reshape(-1).astype(jnp.int32), dst.reshape(-1).astype(jnp.int32),
            label.reshape(-1).astype(jnp.int32), score.reshape(-1).astype(jnp.float32),
            final.astype(jnp.float32))


@partial(jax.jit, static_argnames=("n_heard",))
def _simulate_batch(key, syl, length, log_conf, ch: Channel, n_heard: int):
    draws = jax.random.uniform(key, (syl.shape[0], n_heard, _DRAWS))
    return jax.vmap(_simulate, in_axes=(0, 0, 0, None, None, None))(draws, syl, length, log_conf, ch, n_heard)


def recognize(key, utterances: Sequence[Sequence[int]], ch: Channel | None = None,
              confusion: np.ndarray | None = None) -> Recognition:
    """Simulated recognition of spoken syllable strings (all utterances in one vmapped call)."""
    ch = channel() if ch is None else ch
    confusion = confusion_matrix() if confusion is None else confusion
    u = len(utterances)
    L = -(-max(1, max(len(x) for x in utterances)) // 8) * 8  # a few shapes: compiled once each
    syl = np.zeros((u, L), np.int32)
    for i, x in enumerate(utterances):
        syl[i, :len(x)] = x
    length = np.array([len(x) for x in utterances], np.int32)
    n_heard = 2 * L if ch.p_ins > 0 else L
    log_conf = jnp.log(jnp.asarray(confusion, jnp.float32))
    arrays = _simulate_batch(key, jnp.asarray(syl), jnp.asarray(length), log_conf,
                             Channel(*map(jnp.float32, ch)), n_heard)
    batch = LatticeBatch(*(np.asarray(a) for a in arrays))
    lattices = unstack(batch)
    if ch.alignments > 1 or ch.jitter or ch.offset or ch.p_join:  # else ``align`` would change nothing
        rng = host_rng(jax.random.bits(jax.random.fold_in(key, 1), (4,), jnp.uint32))
        lattices = [align(rng, l, ch) for l in lattices]
    return Recognition(lattices, [best_path(l) for l in lattices], batch)


def align(rng: np.random.Generator, lat: Lattice, ch: Channel) -> Lattice:
    """The lattice with arcs of two syllables joined (``ch.p_join``), every node but the start
    held at ``ch.alignments`` copies (a word graph's nearby boundary times) and ``ch.offset`` added
    to every arc score (see the module's text). Copies of node n >= 1 are 1 + (n - 1) A + a, so
    the order stays topological."""
    A = int(ch.alignments)
    n = lat.n_nodes
    src, dst, labels, score = _join(rng, lat, ch.p_join)
    copies = np.where(np.arange(n) == 0, 1, A)
    first = np.concatenate([[0], 1 + (np.arange(1, n) - 1) * A])
    shift = ch.jitter * rng.standard_normal((n, A))
    # one row per (arc, copy of its source): the same copy of the destination, or another
    arc = np.repeat(np.arange(src.size), copies[src])
    a = np.arange(arc.size) - np.repeat(np.cumsum(copies[src]) - copies[src], copies[src])
    u = rng.random((arc.size, 3))
    b = np.where((src[arc] == 0) | (u[:, 0] < ch.p_cross), (u[:, 1] * A).astype(int), a)
    extra = (u[:, 2] < ch.p_extra) & (A > 1)  # one more copy: another than ``b``
    b2 = (b + 1 + rng.integers(0, max(A - 1, 1), arc.size)) % A
    arc, a, b = np.concatenate([arc, arc[extra]]), np.concatenate([a, a[extra]]), np.concatenate([b, b2[extra]])
    syllables = np.array([len(l) for l in labels])  # a joined arc has both arcs' offsets
    moved = score[arc] + shift[dst[arc], b] + ch.offset * syllables[arc]
    final = np.full(1 + (n - 1) * A, -np.inf, np.float32)
    fin = np.flatnonzero(np.isfinite(lat.final))
    for f in fin:
        final[first[f]:first[f] + copies[f]] = lat.final[f]
    arcs = [Arc(int(first[src[k]] + x), int(first[dst[k]] + y), labels[k], float(w))
            for k, x, y, w in zip(arc, a, b, moved)]
    return from_arcs(arcs, {int(k): float(final[k]) for k in np.flatnonzero(np.isfinite(final))}, 0,
                     allow_empty=True)


def _join(rng: np.random.Generator, lat: Lattice, p_join: float):
    """The lattice's arcs as (src, dst, label tuples, score), and with probability ``p_join`` per
    arc one more: that arc and the best-scoring arc leaving its destination, as one arc of both
    syllables with their summed score."""
    src, dst, score = lat.src.astype(np.int64), lat.dst.astype(np.int64), lat.score.astype(np.float64)
    labels = [(int(l),) for l in lat.label]
    if p_join <= 0.0 or src.size == 0:
        return src, dst, labels, score
    best = np.full(lat.n_nodes, -1)
    order = np.lexsort((score, src))  # by source, the best-scoring arc last
    best[src[order]] = order
    nxt = best[dst]
    join = (rng.random(src.size) < p_join) & (nxt >= 0)
    i, j = np.flatnonzero(join), nxt[join]
    return (np.concatenate([src, src[i]]), np.concatenate([dst, dst[j]]),
            labels + [labels[x] + labels[y] for x, y in zip(i, j)],
            np.concatenate([score, score[i] + score[j]]))
