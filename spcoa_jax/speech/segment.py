"""Unsupervised word discovery: ``segment(key, lattices_or_strings, method=…)``.

- ``lattice``: latticelm (Neubig et al. 2012). Blocked Gibbs over utterances: remove the
  utterance's words from the word bigram language model (``npylm.WordModel``), draw a path
  through its lattice *and* a segmentation of it jointly by forward filtering (exact sum over
  all paths, segmentations and previous words) and backward sampling, add the words back.
  Arc scores are scaled by an acoustic-model weight ``amw``; the acoustic scores are annealed
  (their inverse temperature rises from ``beta0`` to 1; the language model is not tempered, which
  keeps the bigram's forward sum factorized, see ``sample_words``), and the Pitman-Yor
  hyper-parameters are resampled after every sweep. Optionally (``type_moves``), type-based
  split/merge moves of whole word types run between the sweeps (``type_moves.TypeMoves``). The
  result is each utterance's most probable path and segmentation under the final model.
- ``nbest1``: the same sampler on the recognizer's 1-best string (1-best NPYLM).
- ``bos``: bag of syllables, every syllable of the 1-best is a word.

The forward pass is vectorized with numpy: each utterance's candidate words (lattice paths of
up to ``max_word`` syllables, within ``beam`` nats of the best path of that start and length)
are enumerated once; a draw scores all of them at once and sums over segmentations with one
small triangular solve over the lattice nodes and the few words that start a bigram the model has
seen.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from scipy.linalg.lapack import dtrtrs

from spcoa_jax.errors import SpcoaError
from spcoa_jax.host_rng import host_rng
from spcoa_jax.speech.lattice import Lattice, best_path, chain
from spcoa_jax.speech.npylm import EOS_BASE, PAD_CELL, WordModel, spelling_pairs
from spcoa_jax.speech.syllables import S, syllables_to_romaji
from spcoa_jax.speech.type_moves import TypeMoves

METHODS = ("lattice", "nbest1", "bos")
"""Word segmentation methods: latticelm, 1-best NPYLM, bag of syllables."""
_NATS_PER_SYLLABLE = 3.0  # potential that keeps the forward sums near 1 (any value is exact)


class Segmentation(NamedTuple):
    """What the spatial-concept sampler consumes: O_{t,B} and what its columns mean."""
    words: tuple[tuple[tuple[int, ...], ...], ...]  # per utterance, words as syllable ids
    vocab: tuple[str, ...]                          # romaji of each column of O
    O: np.ndarray                                   # [N, V] int32 bag-of-words counts


class Candidates(NamedTuple):
    """An utterance's candidate words (lattice paths, grouped by end node) and the end of the
    utterance as one pseudo-word per final node, from it to the extra node ``F``. Nodes are the
    lattice's word boundaries (start, final, and where a candidate begins or ends), renumbered
    in order: F of them."""
    start: np.ndarray     # [P] node where the word starts
    end: np.ndarray       # [P] node where it ends (sorted; the EOS pseudo-words end at F)
    ac: np.ndarray        # [P] summed arc log-scores (the final weight for EOS)
    wtype: np.ndarray     # [P] word type id (W for EOS)
    offsets: np.ndarray   # [F + 2] words ending at node n are offsets[n]:offsets[n+1]
    viterbi: np.ndarray   # [F] best log-score from the start (for the potential)
    depth: np.ndarray     # [F] syllables on that best path
    types: np.ndarray     # [Q + 1] the distinct word types among the paths (sorted), then W:
                          # as a context BOS, as a dish EOS
    inverse: np.ndarray   # [P] index of each word's type in ``types`` (Q for EOS)
    cell_h: np.ndarray    # [Z] spelling-model cells the types use: context syllable (or BOW)
    cell_s: np.ndarray    # [Z] and syllable (or EOW)
    spelling: np.ndarray  # [Q, max_word + 1] each type's cells, as indices into them (Z: padding)
    by_type: np.ndarray   # [P] word indices sorted by ``inverse``
    type_offsets: np.ndarray  # [Q + 2] words of local type q are by_type[type_offsets[q]:…[q+1]]
    end_code: np.ndarray  # [P] sorted end * (Q + 1) + inverse of the real words
    end_order: np.ndarray  # [P] the word of each ``end_code``
    arcs: np.ndarray      # [P, max_word] each word's arcs (indices into the lattice), -1 padded
    best_ac: np.ndarray   # [P] the best path's summed log-score (``ac`` sums over paths: merged)
    member_of: np.ndarray | None  # [M] the candidate of each merged path (None: nothing merged)
    member_ac: np.ndarray | None  # [M] and that path's summed log-score


def _enumerate(lat: Lattice, max_word: int, beam: float, whole_arcs: bool = True):
    """All paths of 1..max_word arcs: (start, end, ac, syllables [P, max_word] -1 padded,
    arcs [P, max_word] -1 padded: the arcs' indices in ``lat``). ``whole_arcs``: no path starts
    or ends at a ``joined`` node (inside a recognizer's multi-syllable arc)."""
    order = np.argsort(lat.src, kind="stable")
    src, dst, lab, sc = lat.src[order], lat.dst[order], lat.label[order], lat.score[order].astype(float)
    outdeg = np.bincount(src, minlength=lat.n_nodes)
    first = np.concatenate([[0], np.cumsum(outdeg)[:-1]])
    start, end, ac = src.copy(), dst.copy(), sc.copy()
    syl = np.full((src.size, max_word), -1, np.int64)
    syl[:, 0] = lab
    arcs = np.full((src.size, max_word), -1, np.int64)
    arcs[:, 0] = order
    levels = [(start, end, ac, syl, arcs)]
    for k in range(1, max_word):
        n = outdeg[end]
        if n.sum() == 0:
            break
        rep = np.repeat(np.arange(end.size), n)
        arc = first[end[rep]] + np.arange(rep.size) - np.repeat(np.cumsum(n) - n, n)
        start, end, ac = start[rep], dst[arc], ac[rep] + sc[arc]
        syl, arcs = syl[rep].copy(), arcs[rep].copy()
        syl[:, k], arcs[:, k] = lab[arc], order[arc]
        best = np.full(lat.n_nodes, -np.inf)
        np.maximum.at(best, start, ac)
        # pruned level by level, so every prefix of a kept path is kept (a type move's split needs it)
        keep = ac >= best[start] - beam
        start, end, ac, syl, arcs = start[keep], end[keep], ac[keep], syl[keep], arcs[keep]
        levels.append((start, end, ac, syl, arcs))
    out = [np.concatenate(x) for x in zip(*levels)]
    if whole_arcs and lat.joined is not None:
        ok = ~lat.joined[out[0]] & ~lat.joined[out[1]]
        out = [x[ok] for x in out]
    return out


def _viterbi(lat: Lattice):
    best = np.full(lat.n_nodes, -np.inf)
    best[0] = 0.0
    depth = np.zeros(lat.n_nodes)
    for k in np.argsort(lat.src, kind="stable"):
        v = best[lat.src[k]] + lat.score[k]
        if v > best[lat.dst[k]]:
            best[lat.dst[k]], depth[lat.dst[k]] = v, depth[lat.src[k]] + 1
    return best, depth


def _merge_paths(start, end, ac, wt, arcs, n_types: int):
    """One candidate per (start, end, word type), the arcs those of the best path: (start, end,
    ac, wt, arcs, best_ac, member_of, member_ac), ``ac`` the paths' summed likelihood. A real
    lattice holds the same syllables at many alignments (the dev folder's 13,000 paths a
    lattice are 1,200 words)."""
    code = (start.astype(np.int64) * (end.max() + 1) + end) * (n_types + 1) + wt
    order = np.lexsort((-ac, code))
    code, sorted_ac = code[order], ac[order]
    new = np.r_[True, code[1:] != code[:-1]]
    if new.all():
        return start, end, ac, wt, arcs, ac, None, None
    head = np.flatnonzero(new)
    group = np.cumsum(new) - 1
    best = sorted_ac[head]
    keep = order[head]
    return (start[keep], end[keep], _sum_paths(best, group, sorted_ac), wt[keep], arcs[keep],
            best, group, sorted_ac)


def _sum_paths(best, member_of, member_ac, scale: float = 1.0):
    """log sum over each candidate's paths of exp(scale * their log-score)."""
    return scale * best + np.log(np.bincount(member_of, weights=np.exp(scale * (member_ac - best[member_of])),
                                             minlength=best.size))


def word_scores(cand: Candidates, scale: float) -> np.ndarray:
    """[P] each candidate's log acoustic weight at inverse temperature × weight ``scale``: the
    log of the sum over its paths of exp(scale · path score), as without merging."""
    if cand.member_of is None or scale == 1.0:
        return scale * cand.ac
    out = scale * cand.ac
    real = cand.offsets[-2]  # the EOS pseudo-words come last
    out[:real] = _sum_paths(cand.best_ac[:real], cand.member_of, cand.member_ac, scale)
    return out


def candidates(lattices: Sequence[Lattice], max_word: int = 8, beam: float = 6.0,
               whole_arcs: bool = True, merge: bool = True):
    """Every utterance's ``Candidates`` and the shared table of word types [W, max_word].

    ``merge``: paths of the same word between the same nodes are one candidate (``_merge_paths``);
    the draws stay exact (``word_scores``). Type moves need each path (they split words along its
    arcs)."""
    paths = [_enumerate(l, max_word, beam, whole_arcs) for l in lattices]
    rows = np.concatenate([p[3] for p in paths]) if paths else np.zeros((0, max_word), np.int64)
    if (S + 2) ** max_word < 2 ** 63:  # a word of <= 9 syllables packs into one int64: a 1-D sort
        code = ((rows + 1) * (S + 2) ** np.arange(max_word)).sum(1)
        _, first, inverse = np.unique(code, return_index=True, return_inverse=True)
    else:  # the same order (most significant syllable last), sorted row-wise
        _, first, inverse = np.unique(rows[:, ::-1], axis=0, return_index=True, return_inverse=True)
    types = rows[first]
    n_types = types.shape[0]
    pairs = spelling_pairs(types)
    out, offset = [], 0
    for lat, (start, end, ac, syl, arcs) in zip(lattices, paths):
        wt = inverse[offset:offset + start.size]
        offset += start.size
        best_ac, member_of, member_ac = ac, None, None
        if merge and start.size:
            start, end, ac, wt, arcs, best_ac, member_of, member_ac = _merge_paths(start, end, ac, wt, arcs, n_types)
        # the states are the nodes where a word may begin or end (not those inside an arc of
        # several syllables): renumbered in order, they keep the forward solve small
        fin = np.flatnonzero(np.isfinite(lat.final))
        kept = np.unique(np.concatenate([[0], start, end, fin]))
        start, end, fin = (np.searchsorted(kept, x) for x in (start, end, fin))
        n = kept.size
        o = np.argsort(end, kind="stable")
        utypes, uinv = np.unique(wt, return_inverse=True)
        q = utypes.size
        start = np.concatenate([start[o], fin])
        end = np.concatenate([end[o], np.full(fin.size, n)])
        ends = lat.final[kept[fin]].astype(float)
        ac, best_ac = np.concatenate([ac[o], ends]), np.concatenate([best_ac[o], ends])
        if member_of is not None:  # the merged paths follow their candidates into end order
            member_of = np.argsort(o)[member_of]
        arcs = np.concatenate([arcs[o], np.full((fin.size, max_word), -1)])
        wtype = np.concatenate([wt[o], np.full(fin.size, n_types)])
        local = np.concatenate([uinv.reshape(-1)[o], np.full(fin.size, q)])
        v, d = (x[kept] for x in _viterbi(lat))
        cells, spelling = np.unique(pairs[utypes], return_inverse=True)
        if cells.size and cells[-1] == PAD_CELL:  # the largest id: the padding cell sorts last, at Z
            cells = cells[:-1]
        cell_h, cell_s = np.divmod(cells, S + 1)
        by_type = np.argsort(local, kind="stable")
        real = start.size - fin.size
        code = end[:real] * (q + 1) + local[:real]
        end_order = np.argsort(code, kind="stable")
        out.append(Candidates(start, end, ac, wtype,
                              np.concatenate([[0], np.cumsum(np.bincount(end, minlength=n + 1))]),
                              v, d, np.append(utypes, n_types), local, cell_h, cell_s, spelling.reshape(q, max_word + 1), by_type,
                              np.concatenate([[0], np.cumsum(np.bincount(local, minlength=q + 1))]),
                              code[end_order], end_order, arcs, best_ac, member_of, member_ac))
    return out, types


def _seen_pairs(model: WordModel, cand: Candidates):
    """The word bigrams of ``cand`` the model has seen, as word pairs (j, k) with end_j = start_k
    (j = -1: BOS) and their own part of p(k | j), (c - d t) / (theta + C)."""
    q = cand.types.size - 1
    h, w, own = model.word2.served()
    # both ends must be types of this utterance (``types`` is sorted; BOS and EOS = W sort last, at q)
    v_loc = np.minimum(np.searchsorted(cand.types, h), q)
    w_loc = np.minimum(np.searchsorted(cand.types, w), q)
    ok = (cand.types[v_loc] == h) & (cand.types[w_loc] == w)
    v_loc, w_loc, delta = v_loc[ok], w_loc[ok], own[ok]
    # every word k of type w, then every word j of type v ending where k starts
    n = cand.type_offsets[w_loc + 1] - cand.type_offsets[w_loc]
    r = np.repeat(np.arange(w_loc.size), n)
    k = cand.by_type[np.repeat(cand.type_offsets[w_loc], n) + np.arange(r.size) - np.repeat(np.cumsum(n) - n, n)]
    code = cand.start[k] * (q + 1) + v_loc[r]
    lo = np.searchsorted(cand.end_code, code, "left")
    m = np.searchsorted(cand.end_code, code, "right") - lo
    bos = (v_loc[r] == q) & (cand.start[k] == 0)
    m = np.where(v_loc[r] == q, bos.astype(np.int64), m)
    rr = np.repeat(np.arange(r.size), m)
    step = np.arange(rr.size) - np.repeat(np.cumsum(m) - m, m)
    j = np.where(v_loc[r[rr]] == q, -1, cand.end_order[np.minimum(lo[rr] + step, cand.end_order.size - 1)])
    return j, k[rr], delta[r[rr]]


def sample_words(rng, model: WordModel, cand: Candidates, beta: float = 1.0, amw: float = 1.0):
    """Draw one path and segmentation of an utterance, exactly, given the other utterances.

    Returns the indices into ``cand`` of the words, in order. The weight of a word k after
    word j is exp(beta·amw·ac_k) p(k | j). Forward filtering over the states (node, last word)
    factors p(k | j) = lambda_j p1(k) + delta_jk, where delta is non-zero only for bigrams
    other utterances use: the first term sums at the nodes, A(n) = sum of lambda_j alpha_j over
    the words ending at n, and the words that start a seen bigram keep their own alpha. One
    triangular solve over [A, alpha_seen] is the exact forward sum; ``phi`` is a node potential that
    keeps it near 1 and cancels out of every draw.
    """
    n = cand.viterbi.size
    if n == 1:
        return []
    q = cand.types.size - 1
    s, e, t = cand.start, cand.end, cand.inverse
    scale = beta * amw
    fin = slice(cand.offsets[n], cand.offsets[n + 1])  # the EOS pseudo-words
    phi = np.empty(n + 1)
    phi[:n] = scale * cand.viterbi - _NATS_PER_SYLLABLE * cand.depth
    ac = word_scores(cand, scale)
    phi[n] = np.max(phi[s[fin]] + ac[fin])
    p1, lam_ctx, lam = _factors(model, cand)
    E = np.exp(ac + phi[s] - phi[e])
    Ep = E * p1[t]
    j, k, delta = _seen_pairs(model, cand)
    seen = np.unique(j[j >= 0])
    size = n + 1 + seen.size
    pos_k = np.searchsorted(seen, k)
    col_j = np.where(j >= 0, n + 1 + np.searchsorted(seen, j), size)  # column ``size``: the constant 1 of BOS
    k_seen = seen[np.minimum(pos_k, seen.size - 1)] == k if seen.size else k < 0
    Ed = E[k] * delta
    rows = np.concatenate([e, e[k], n + 1 + pos_k[k_seen], np.arange(n + 1, size)])
    cols = np.concatenate([s, col_j, col_j[k_seen], s[seen]])
    vals = np.concatenate([lam * Ep, lam[k] * Ed, Ed[k_seen], Ep[seen]])
    # in topological order (a seen word's own alpha just before its end node; ``seen`` is sorted
    # by end) the system is unit lower-triangular: forward substitution of non-negative terms is
    # exact, where a general solve loses precision or fails as the weights spread over decades
    e_seen = e[seen]
    rank = np.concatenate([np.arange(n + 1) + np.searchsorted(e_seen, np.arange(n + 1), "right"),
                           e_seen + np.arange(seen.size), [size]])
    m = np.bincount(rank[rows] * (size + 1) + rank[cols], weights=vals,
                    minlength=size * (size + 1)).reshape(size, size + 1)
    b = m[:, size].copy()
    b[rank[0]] += lam_ctx[q]
    x = dtrtrs(np.eye(size) - m[:, :size], b, lower=1, unitdiag=1)[0][rank[:size]]
    a_j = np.where(j >= 0, x[np.minimum(col_j, size - 1)], 1.0)
    alpha = np.maximum(Ep * x[s] + np.bincount(k, weights=Ed * a_j, minlength=s.size), 0.0)
    # backward: the predecessor j of word w has weight lambda_j alpha_j p1(w) + alpha_j delta_jw;
    # p1(w) is common to all j, so without a seen bigram into w the weights are lambda_j alpha_j
    al = alpha * lam
    real = j >= 0
    by_k = np.argsort(k[real], kind="stable")
    k_into, j_into, d_into = k[real][by_k], j[real][by_k], delta[real][by_k]
    out = []
    w = fin.start + _pick(rng, alpha[fin])
    while s[w] != 0:
        lo, hi = cand.offsets[s[w]], cand.offsets[s[w] + 1]
        weights = al[lo:hi]
        a, b = np.searchsorted(k_into, w), np.searchsorted(k_into, w, "right")
        if b > a:  # seen bigrams into w
            weights = weights * p1[t[w]]
            np.add.at(weights, j_into[a:b] - lo, alpha[j_into[a:b]] * d_into[a:b])
        w = lo + _pick(rng, weights)
        out.append(w)
    out.reverse()
    return out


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
    log_p0 = np.empty(cand.types.size)
    log_p0[:-1] = model.log_cells(cand.cell_h, cand.cell_s)[cand.spelling].sum(1) + np.log1p(-EOS_BASE)
    log_p0[-1] = np.log(EOS_BASE)
    p1 = model.unigram_prob(cand.types, log_p0)
    lam_ctx = model.word2.backoff(cand.types)
    lam = lam_ctx[cand.inverse]
    n = cand.viterbi.size
    lam[cand.offsets[n]:cand.offsets[n + 1]] = 1.0
    return p1, lam_ctx, lam


def _pick(rng, weights) -> int:
    cum = np.cumsum(np.maximum(weights, 0.0))
    return min(int(np.searchsorted(cum, rng.random() * cum[-1], side="right")), cum.size - 1)


def gibbs(key, lattices: Sequence[Lattice], iterations: int = 100, *, amw: float = 1.0,
          max_word: int = 8, beam: float = 6.0, anneal: int | None = None, beta0: float = 0.3,
          resample: bool = True, decode: bool = True, type_moves: int = 0, type_every: int = 1,
          whole_arcs: bool = True):
    """latticelm's blocked Gibbs sampler; returns each utterance's words (syllable tuples).

    ``decode``: after the last sweep, each utterance gets its most probable path and
    segmentation given the others (``best_words``) instead of its last sample.
    ``type_moves``: split/merge proposals of whole word types (``type_moves.TypeMoves``) after
    every ``type_every``-th sweep (0: none).
    """
    rng = host_rng(jax.random.bits(key, (4,), jnp.uint32))  # 128 bits of the key
    cands, types = candidates(lattices, max_word, beam, whole_arcs, merge=not type_moves)
    model = WordModel(types)
    moves = TypeMoves(cands, types, max_word) if type_moves else None
    anneal = max(1, iterations // 3) if anneal is None else anneal
    current: list[list[int]] = [[] for _ in cands]
    sigma = np.zeros(len(cands), np.int64)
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
                sigma[u] = moves.sites(u, current[u])
        if type_moves and (it + 1) % type_every == 0:
            for _ in range(type_moves):
                moves.step(rng, model, current, sigma)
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
