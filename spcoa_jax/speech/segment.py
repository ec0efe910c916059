"""Unsupervised word discovery: ``segment(key, lattices_or_strings, method=…)``.

- ``lattice``: latticelm (Neubig et al. 2012). Blocked Gibbs over utterances: remove the
  utterance's words from the word bigram language model (``npylm.WordModel``), draw a path
  through its lattice *and* a segmentation of it jointly by forward filtering (exact sum over
  all paths, segmentations and previous words) and backward sampling, add the words back.
  Arc scores are scaled by an acoustic-model weight ``amw``; the acoustic scores are annealed
  (their inverse temperature rises from ``beta0`` to 1; the language model is not tempered, which
  keeps the bigram's forward sum factorized, see ``sample_words``), and the Pitman-Yor
  hyper-parameters are resampled after every sweep. Between the sweeps, ``type_moves`` type-based
  split/merge moves change every occurrence of one word type at once (``type_moves.TypeMoves``;
  ``TYPE_MOVES`` by default). The result is each utterance's most probable path and
  segmentation under the final model.
- ``nbest1``: the same sampler on the recognizer's 1-best string (1-best NPYLM).
- ``bos``: bag of syllables, every syllable of the 1-best is a word.

Each utterance's candidate words (lattice paths of up to ``max_word`` syllables, within ``beam``
nats of the best path of that start and length; ``candidates``) are enumerated once; a draw is
one compiled pass over their nodes (``ffbs``), and the seating stays in Python (``pitman_yor``).
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.host_rng import host_rng
from spcoa_jax.speech import ffbs
from spcoa_jax.speech.candidates import Candidates, candidates
from spcoa_jax.speech.lattice import Lattice, best_path, chain
from spcoa_jax.speech.npylm import WordModel
from spcoa_jax.speech.syllables import syllables_to_romaji
from spcoa_jax.speech.type_moves import TypeMoves

METHODS = ("lattice", "nbest1", "bos")
"""Word segmentation methods: latticelm, 1-best NPYLM, bag of syllables."""
TYPE_MOVES = 10
"""Type moves after each sweep by default: chosen on the Julius dev folder (sentence PAR 0.777
against 0.766 without, 30 seeds) and the simulated SIGVerseV2 lattices (0.789 against 0.786);
history: docs/log.md."""
_NATS_PER_SYLLABLE = 3.0  # potential that keeps the forward sums near 1 (any value is exact)


class Segmentation(NamedTuple):
    """What the spatial-concept sampler consumes: O_{t,B} and what its columns mean."""
    words: tuple[tuple[tuple[int, ...], ...], ...]  # per utterance, words as syllable ids
    vocab: tuple[str, ...]                          # romaji of each column of O
    O: np.ndarray                                   # [N, V] int32 bag-of-words counts


def _seen_pairs(model: WordModel, cand: Candidates):
    """The word bigrams of ``cand`` the model has seen, as word pairs (j, k) with end_j = start_k
    (j = -1: BOS) and their own part of p(k | j), (c - d t) / (theta + C)."""
    return ffbs.seen_pairs(cand.types, cand.start, cand.by_type, cand.type_offsets, cand.end_code,
                           cand.end_order, model.word2.state())


def sample_words(rng, model: WordModel, cand: Candidates, beta: float = 1.0, amw: float = 1.0):
    """Draw one path and segmentation of an utterance, exactly, given the other utterances.

    Returns the indices into ``cand`` of the words, in order. The weight of a word k after
    word j is exp(beta·amw·ac_k) p(k | j), summed over the states (node, last word) by forward
    filtering and drawn back by backward sampling (``ffbs.draw``, which says how the bigram's
    back-off keeps that one pass over the nodes).
    """
    n = cand.viterbi.size
    if n == 1:
        return []
    p1, lam_ctx, lam = _factors(model, cand)
    j, k, delta = _seen_pairs(model, cand)
    members = (np.zeros(0, np.int64), np.zeros(0)) if cand.member_of is None else (cand.member_of, cand.member_ac)
    path = ffbs.draw(rng.random(n + 1), beta * amw, _NATS_PER_SYLLABLE, cand.start, cand.end,
                     cand.inverse, cand.offsets, cand.ac, cand.best_ac, *members, cand.viterbi,
                     cand.depth, p1, lam_ctx[-1], lam, j, k, delta)
    return path.tolist()


def best_words(model: WordModel, cand: Candidates, amw: float = 1.0):
    """The most probable path and segmentation of an utterance given the other utterances
    (max-product over the same states as ``sample_words``, in log space, node by node)."""
    n = cand.viterbi.size
    if n == 1:
        return []
    q = cand.types.size - 1
    s, t = cand.start, cand.inverse
    p1, lam_ctx, lam = _factors(model, cand)
    j, k, delta = _seen_pairs(model, cand)
    lam_j = np.where(j >= 0, lam_ctx[np.where(j >= 0, t[j], q)], lam_ctx[q])
    log_pair = np.log(lam_j * p1[t[k]] + delta)  # the whole p(k | j) of a seen bigram
    log_e = amw * cand.best_ac + np.log(p1[t])
    score = np.full(s.size, -np.inf)
    back = np.full(s.size, -1)
    best = np.full(n + 1, -np.inf)  # max over words j ending at the node of lambda_j alpha_j
    arg = np.full(n + 1, -1)
    best[0] = np.log(lam_ctx[q])
    for node in range(1, n + 1):
        lo, hi = cand.offsets[node], cand.offsets[node + 1]
        if lo == hi:
            continue
        ks = np.arange(lo, hi)
        score[ks] = log_e[ks] + best[s[ks]]
        back[ks] = arg[s[ks]]
        mine = (k >= lo) & (k < hi)
        for jj, kk, lp in zip(j[mine], k[mine], log_pair[mine]):
            v = amw * cand.best_ac[kk] + lp + (0.0 if jj < 0 else score[jj])
            if v > score[kk]:
                score[kk], back[kk] = v, jj
        m = lo + int(np.argmax(np.log(lam[ks]) + score[ks]))
        best[node], arg[node] = np.log(lam[m]) + score[m], m
    out = []
    w = back[arg[n]]
    while w >= 0:
        out.append(int(w))
        w = back[w]
    return out[::-1]


def _factors(model: WordModel, cand: Candidates):
    """p1 of the utterance's types and EOS [Q+1], the back-off weights lambda of its contexts
    (types and BOS) [Q+1], and lambda of each word [P] (1 for EOS, which nothing follows)."""
    n = cand.viterbi.size
    return model.factors(cand.types, cand.cell_h, cand.cell_s, cand.spelling, cand.inverse,
                         slice(cand.offsets[n], cand.offsets[n + 1]))


def gibbs(key, lattices: Sequence[Lattice], iterations: int = 100, *, amw: float = 1.0,
          max_word: int = 8, beam: float = 6.0, anneal: int | None = None, beta0: float = 0.3,
          resample: bool = True, decode: bool = True, type_moves: int = TYPE_MOVES, type_every: int = 1,
          whole_arcs: bool = True):
    """latticelm's blocked Gibbs sampler; returns each utterance's words (syllable tuples).

    ``decode``: after the last sweep, each utterance gets its most probable path and
    segmentation given the others (``best_words``) instead of its last sample.
    ``type_moves``: split/merge proposals of whole word types (``type_moves.TypeMoves``) after
    every ``type_every``-th sweep (0: none).
    """
    rng = host_rng(jax.random.bits(key, (4,), jnp.uint32))  # 128 bits of the key
    cands, types = candidates(lattices, max_word, beam, whole_arcs)
    model = WordModel(types)
    moves = TypeMoves(cands, types, max_word) if type_moves else None
    anneal = max(1, iterations // 3) if anneal is None else anneal
    current: list[list[int]] = [[] for _ in cands]
    site_counts = np.zeros(len(cands), np.int64)
    for it in range(iterations):
        beta = min(1.0, beta0 + (1.0 - beta0) * it / anneal)
        for u in rng.permutation(len(cands)):
            c = cands[u]
            if c.viterbi.size == 1:
                continue
            if current[u]:
                model.remove(rng, c.wtype[current[u]].tolist())
            current[u] = sample_words(rng, model, c, beta, amw)
            model.add(rng, c.wtype[current[u]].tolist())
            if type_moves:
                site_counts[u] = moves.sites(u, current[u])
        if type_moves and (it + 1) % type_every == 0:
            for _ in range(type_moves):
                moves.step(rng, model, current, site_counts, beta * amw)
        if resample:
            model.resample(rng)
    for u in range(len(cands)) if decode else ():
        c = cands[u]
        if current[u]:
            model.remove(rng, c.wtype[current[u]].tolist())
            current[u] = best_words(model, c, amw)
            model.add(rng, c.wtype[current[u]].tolist())
    return [tuple(tuple(int(s) for s in types[c.wtype[k]] if s >= 0) for k in cur)
            for c, cur in zip(cands, current)]


def _as_lattice(x) -> Lattice:
    return x if isinstance(x, Lattice) else chain(list(x))


def segment(key, lattices_or_strings, method: str = "lattice", iterations: int = 100,
            **options) -> Segmentation:
    """Discover words in utterances (lattices, or syllable strings for ``nbest1`` / ``bos``).

    ``options`` go to ``gibbs`` (``amw``, ``max_word``, ``beam``, ``anneal``, ``beta0``,
    ``resample``, ``decode``, ``type_moves``, ``type_every``).
    """
    if method not in METHODS:
        raise SpcoaError(f"unknown method {method!r}, expected one of {', '.join(METHODS)}", key="method")
    items = list(lattices_or_strings)
    if method == "lattice":
        words = gibbs(key, [_as_lattice(x) for x in items], iterations, **options)
    else:
        one_best = [best_path(x) if isinstance(x, Lattice) else list(x) for x in items]
        if method == "nbest1":
            words = gibbs(key, [chain(s) for s in one_best], iterations, **options)
        else:
            words = [tuple((s,) for s in x) for x in one_best]
    return segmentation_of(words)


def segmentation_of(words) -> Segmentation:
    """Words per utterance -> ``Segmentation`` (vocabulary in order of first use)."""
    index: dict[tuple[int, ...], int] = {}
    for ws in words:
        for w in ws:
            index.setdefault(w, len(index))
    O = np.zeros((len(words), len(index)), np.int32)
    for t, ws in enumerate(words):
        for w in ws:
            O[t, index[w]] += 1
    return Segmentation(tuple(tuple(ws) for ws in words), tuple(syllables_to_romaji(w) for w in index), O)
