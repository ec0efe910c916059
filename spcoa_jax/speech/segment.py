"""Unsupervised word discovery: ``segment(key, lattices_or_strings, method=…)``.

- ``lattice``: latticelm (Neubig et al. 2012). Blocked Gibbs over utterances: remove the
  utterance's words from the word n-gram language model (``npylm.WordModel``, a bigram or
  latticelm's trigram over a syllable n-gram spelling model), draw a path through its lattice
  *and* a segmentation of it jointly by forward filtering (exact sum over all paths,
  segmentations and histories) and backward sampling, add the words back. Arc scores are
  scaled by an acoustic-model weight ``amw``; the acoustic scores are annealed (their inverse
  temperature rises from ``beta0`` to 1; the language model is not tempered, which keeps the
  forward sum factorized, see ``forward``), and the Pitman-Yor hyper-parameters are resampled
  after every sweep. The result is each utterance's most probable path and segmentation under
  the final model.
- ``nbest1``: the same sampler on the recognizer's 1-best string (1-best NPYLM).
- ``bos``: bag of syllables, every syllable of the 1-best is a word.

The forward pass is vectorized with numpy: each utterance's candidate words (lattice paths of
up to ``max_word`` syllables, within ``beam`` nats of the best path of that start and length)
are enumerated once; a draw scores all of them at once and sums over segmentations with one
small linear solve over the lattice nodes, the few words that start a bigram the model has
seen and the few word pairs that are a trigram context it has seen.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.lattice import Lattice, best_path, chain
from spcoa_jax.speech.npylm import EOS_BASE, WordModel, check_orders, pad_cell, spelling_cells
from spcoa_jax.speech.syllables import S, syllables_to_romaji

METHODS = ("lattice", "nbest1", "bos")
_NATS_PER_SYLLABLE = 3.0  # potential that keeps the forward sums near 1 (any value is exact)


class Segmentation(NamedTuple):
    """What the spatial-concept sampler consumes: O_{t,B} and what its columns mean."""
    words: tuple[tuple[tuple[int, ...], ...], ...]  # per utterance, words as syllable ids
    vocab: tuple[str, ...]                          # romaji of each column of O
    O: np.ndarray                                   # [N, V] int32 bag-of-words counts


class Candidates(NamedTuple):
    """An utterance's candidate words (lattice paths, grouped by end node) and the end of the
    utterance as one pseudo-word per final node, from it to the extra node ``F`` = n_nodes."""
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


def _enumerate(lat: Lattice, max_word: int, beam: float):
    """All paths of 1..max_word arcs: (start, end, ac, syllables [P, max_word] -1 padded)."""
    order = np.argsort(lat.src, kind="stable")
    src, dst, lab, sc = lat.src[order], lat.dst[order], lat.label[order], lat.score[order].astype(float)
    outdeg = np.bincount(src, minlength=lat.n_nodes)
    first = np.concatenate([[0], np.cumsum(outdeg)[:-1]])
    start, end, ac = src.copy(), dst.copy(), sc.copy()
    syl = np.full((src.size, max_word), -1, np.int64)
    syl[:, 0] = lab
    levels = [(start, end, ac, syl)]
    for k in range(1, max_word):
        n = outdeg[end]
        if n.sum() == 0:
            break
        rep = np.repeat(np.arange(end.size), n)
        arc = first[end[rep]] + np.arange(rep.size) - np.repeat(np.cumsum(n) - n, n)
        start, end, ac = start[rep], dst[arc], ac[rep] + sc[arc]
        syl = syl[rep].copy()
        syl[:, k] = lab[arc]
        best = np.full(lat.n_nodes, -np.inf)
        np.maximum.at(best, start, ac)
        keep = ac >= best[start] - beam
        start, end, ac, syl = start[keep], end[keep], ac[keep], syl[keep]
        levels.append((start, end, ac, syl))
    return [np.concatenate(x) for x in zip(*levels)]


def _viterbi(lat: Lattice):
    best = np.full(lat.n_nodes, -np.inf)
    best[0] = 0.0
    depth = np.zeros(lat.n_nodes)
    for k in np.argsort(lat.src, kind="stable"):
        v = best[lat.src[k]] + lat.score[k]
        if v > best[lat.dst[k]]:
            best[lat.dst[k]], depth[lat.dst[k]] = v, depth[lat.src[k]] + 1
    return best, depth


def candidates(lattices: Sequence[Lattice], max_word: int = 8, beam: float = 6.0, char_order: int = 2):
    """Every utterance's ``Candidates`` and the shared table of word types [W, max_word]
    (spelling cells for a syllable ``char_order``-gram)."""
    paths = [_enumerate(l, max_word, beam) for l in lattices]
    rows = np.concatenate([p[3] for p in paths]) if paths else np.zeros((0, max_word), np.int64)
    # a word of <= 8 syllables (ids < 116) packs into one int64, so unique() is a 1-D sort
    code = ((rows + 1) * (S + 2) ** np.arange(max_word)).sum(1)
    _, first, inverse = np.unique(code, return_index=True, return_inverse=True)
    types = rows[first]
    n_types = types.shape[0]
    pairs = spelling_cells(types, char_order)
    out, offset = [], 0
    for lat, (start, end, ac, syl) in zip(lattices, paths):
        wt = inverse[offset:offset + start.size]
        offset += start.size
        n = lat.n_nodes
        fin = np.flatnonzero(np.isfinite(lat.final))
        o = np.argsort(end, kind="stable")
        utypes, uinv = np.unique(wt, return_inverse=True)
        q = utypes.size
        start = np.concatenate([start[o], fin])
        end = np.concatenate([end[o], np.full(fin.size, n)])
        ac = np.concatenate([ac[o], lat.final[fin].astype(float)])
        wtype = np.concatenate([wt[o], np.full(fin.size, n_types)])
        local = np.concatenate([uinv.reshape(-1)[o], np.full(fin.size, q)])
        v, d = _viterbi(lat)
        cells, spelling = np.unique(pairs[utypes], return_inverse=True)
        if cells.size and cells[-1] == pad_cell(char_order):  # the largest id: the padding cell sorts last, at Z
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
                              code[end_order], end_order))
    return out, types


class Links(NamedTuple):
    """The n-grams other utterances use, placed on one utterance's candidate words (j = -1: BOS).

    p(k | j) = lam_j p1(k) + d2_jk and, for a trigram, p(k | i, j) = lam3_ij p(k | j) + d3_ijk,
    where lam = 1 and d = 0 unless another utterance uses that context or n-gram."""
    p1: np.ndarray        # [Q+1] unigram p1 of the utterance's types, then EOS
    lam: np.ndarray       # [P] bigram back-off weight of each word as a context (1 for EOS)
    lam_bos: float        # bigram back-off weight of BOS
    beta_bos: float       # trigram back-off weight of the context (BOS, BOS); 1 for a bigram
    j2: np.ndarray        # [B] seen bigrams: word j (-1: BOS) …
    k2: np.ndarray        # [B] … then word k starting where j ends,
    d2: np.ndarray        # [B] and d2_jk
    pi: np.ndarray        # [R] seen trigram contexts: word i (-1: BOS) …
    pj: np.ndarray        # [R] … then word j starting where i ends,
    lam3: np.ndarray      # [R] and lam3_ij
    tp: np.ndarray        # [T] seen trigrams: index into the contexts (-1: (BOS, BOS)) …
    tk: np.ndarray        # [T] … then word k starting where its context ends,
    d3: np.ndarray        # [T] and d3


def _adjacent(cand: Candidates, end_code, end_order, n_keys: int, left_key, w_loc, bos):
    """Every (left item l, word k) of served pairs r, given as the key of the left item
    ``left_key[r]`` and the local type of the word ``w_loc[r]``, with l ending where k starts.
    Left items are found through ``end_code`` (sorted end * n_keys + key) and ``end_order``;
    ``bos[r]``: the left item is BOS, which ends at node 0 (l = -1). Returns (l, k, r)."""
    n = cand.type_offsets[w_loc + 1] - cand.type_offsets[w_loc]
    r = np.repeat(np.arange(w_loc.size), n)
    k = cand.by_type[np.repeat(cand.type_offsets[w_loc], n) + np.arange(r.size) - np.repeat(np.cumsum(n) - n, n)]
    code = cand.start[k] * n_keys + left_key[r]
    lo = np.searchsorted(end_code, code, "left")
    m = np.where(bos[r], (cand.start[k] == 0).astype(np.int64), np.searchsorted(end_code, code, "right") - lo)
    rr = np.repeat(np.arange(r.size), m)
    step = np.arange(rr.size) - np.repeat(np.cumsum(m) - m, m)
    l = np.where(bos[r[rr]], -1, end_order[np.minimum(lo[rr] + step, max(end_order.size - 1, 0))]
                 if end_order.size else -1)
    return l, k[rr], r[rr]


def _local(cand: Candidates, w):
    """Local type index of global types ``w`` (BOS/EOS = W -> Q) and whether the utterance has it."""
    q = cand.types.size - 1
    loc = np.minimum(np.searchsorted(cand.types, w), q)
    return loc, cand.types[loc] == w


def links(model: WordModel, cand: Candidates) -> Links:
    """Place the model's served n-grams on the utterance's words (see ``Links``)."""
    q = cand.types.size - 1
    log_p0 = np.empty(cand.types.size)
    log_p0[:-1] = model.log_cells(cand.cell_h, cand.cell_s)[cand.spelling].sum(1) + np.log1p(-EOS_BASE)
    if model.poisson:
        log_p0[:-1] += model.length_correction()[model.length[cand.types[:-1]]]
    log_p0[-1] = np.log(EOS_BASE)
    p1 = model.unigram_prob(cand.types, log_p0)
    lam_ctx = model.words[1].backoff(cand.types)
    lam = lam_ctx[cand.inverse]
    n = cand.viterbi.size
    lam[cand.offsets[n]:cand.offsets[n + 1]] = 1.0
    h, w, own = model.words[1].served()
    v_loc, ok_v = _local(cand, h)
    w_loc, ok_w = _local(cand, w)
    ok = ok_v & ok_w
    j2, k2, r = _adjacent(cand, cand.end_code, cand.end_order, q + 1, v_loc[ok], w_loc[ok], v_loc[ok] == q)
    d2 = own[ok][r]
    none = np.zeros(0, np.int64)
    if model.word_order == 2:
        return Links(p1, lam, float(lam_ctx[q]), 1.0, j2, k2, d2, none, none, np.zeros(0), none, none, np.zeros(0))
    level = model.words[2]
    ids = np.flatnonzero(level.c_total)
    hist = model.history[2][ids]
    lam3_ctx = level.backoff(ids)
    bb = model.context((model.W, model.W))
    beta_bos = float(level.backoff(bb)) if bb is not None and level.c_total[bb] else 1.0
    u_loc, ok_u = _local(cand, hist[:, 0])
    v_loc, ok_v = _local(cand, hist[:, 1])
    ok = ok_u & ok_v & (hist[:, 1] != model.W)
    pi, pj, r = _adjacent(cand, cand.end_code, cand.end_order, q + 1, u_loc[ok], v_loc[ok], u_loc[ok] == q)
    lam3 = lam3_ctx[ok][r]
    key = np.flatnonzero(ok)[r]  # the context of each pair, as an index into ids
    order = np.argsort(cand.end[pj] * ids.size + key, kind="stable")
    h, w, own = level.served()
    w_loc, ok_w = _local(cand, w)
    tkey = np.searchsorted(ids, h)
    tbos = h == (-1 if bb is None else bb)
    tp, tk, r = _adjacent(cand, (cand.end[pj] * ids.size + key)[order], order, ids.size, tkey[ok_w], w_loc[ok_w],
                          tbos[ok_w])
    return Links(p1, lam, float(lam_ctx[q]), beta_bos, j2, k2, d2, pi, pj, lam3, tp, tk, own[ok_w][r])


def _take(a, i, fill):
    """a[i] where i >= 0, else ``fill`` (``a`` may be empty when no i is)."""
    return np.where(i >= 0, a[np.maximum(i, 0)] if a.size else fill, fill)


def _find(a, b, table_a, table_b, P: int):
    """Index of each pair (a, b) of words (-1: BOS) among the pairs (table_a, table_b); -1 where absent."""
    table = (table_a + 1) * (P + 1) + table_b
    if table.size == 0:
        return np.full(np.shape(a), -1)
    order = np.argsort(table, kind="stable")
    code = (a + 1) * (P + 1) + b
    pos = np.minimum(np.searchsorted(table[order], code), table.size - 1)
    return np.where(table[order][pos] == code, order[pos], -1)


def forward(cand: Candidates, ln: Links, beta: float = 1.0, amw: float = 1.0):
    """Exact forward sums over every path, segmentation and history: per word k, a_k = the sum of
    the weights of all paths ending with k (its own weight included) and beta_k = the same with
    each path's trigram back-off lam3 of (previous word, k); and x, the solved unknowns of the
    trigram contexts (alpha of each context pair). Weights carry the node potential ``phi``.

    Summing over the previous word factorizes: what follows word k depends on its predecessor j
    only through lam3_jk and d3 (few pairs), and on k only through lam_k and d2 (few words), so
    one linear solve over the nodes, the contexts of seen bigrams (their beta) and the seen
    trigram contexts (their alpha) is the whole forward pass.
    """
    n = cand.viterbi.size
    s, e, t = cand.start, cand.end, cand.inverse
    P = s.size
    scale = beta * amw
    fin = slice(cand.offsets[n], cand.offsets[n + 1])
    phi = np.empty(n + 1)
    phi[:n] = scale * cand.viterbi - _NATS_PER_SYLLABLE * cand.depth
    phi[n] = np.max(phi[s[fin]] + scale * cand.ac[fin])
    E = np.exp(scale * cand.ac + phi[s] - phi[e])
    J = np.unique(np.concatenate([ln.j2[ln.j2 >= 0], ln.pi[ln.pi >= 0]]))
    R = ln.pj.size
    size = n + 1 + J.size + R
    pos_J = np.full(P + 1, -1)
    pos_J[J] = np.arange(J.size)
    pos_J[P] = size - n - 1  # j = -1 (BOS) reads the last entry: the constant column
    col_b = lambda j: n + 1 + pos_J[j]  # noqa: E731
    col_c = lambda p: np.where(p >= 0, n + 1 + J.size + p, size)  # noqa: E731
    # the terms of a_k and beta_k: (word, column, coefficient); column ``size`` is the constant 1
    word = np.concatenate([np.arange(P), ln.k2, ln.tk, ln.pj])
    col = np.concatenate([s, col_b(ln.j2), col_c(ln.tp), col_c(np.arange(R))])
    val = np.concatenate([E * ln.p1[t], E[ln.k2] * ln.d2 * np.where(ln.j2 >= 0, 1.0, ln.beta_bos),
                          E[ln.tk] * ln.d3, ln.lam3 - 1.0])
    in_a = np.arange(word.size) < word.size - R  # the last R terms are beta's alone
    in_J = pos_J[word] >= 0
    rows = [e[word], col_b(word[in_J])]
    cols = [col, col[in_J]]
    vals = [val * ln.lam[word], val[in_J]]
    if R:
        # alpha of a context pair (i, j) = E_j (p(j | i) beta_i + sum of d3 alpha over the seen trigrams (h, i, j))
        d2_pair = _take(ln.d2, _find(ln.pi, ln.pj, ln.j2, ln.k2, P), 0.0)
        lam_i = _take(ln.lam, ln.pi, ln.lam_bos)
        into = _find(_take(ln.pj, ln.tp, -1), ln.tk, ln.pi, ln.pj, P)
        hit = into >= 0
        rows += [col_c(np.arange(R)), col_c(into[hit])]
        cols += [col_b(ln.pi), col_c(ln.tp[hit])]
        vals += [E[ln.pj] * (lam_i * ln.p1[t[ln.pj]] + d2_pair) * np.where(ln.pi >= 0, 1.0, ln.beta_bos),
                 E[ln.tk[hit]] * ln.d3[hit]]
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    m = np.bincount(rows * (size + 1) + cols, weights=vals, minlength=size * (size + 1)).reshape(size, size + 1)
    b = m[:, size].copy()
    b[0] += ln.lam_bos * ln.beta_bos
    x = np.append(np.linalg.solve(np.eye(size) - m[:, :size], b), 1.0)
    a = np.maximum(np.bincount(word[in_a], weights=val[in_a] * x[col[in_a]], minlength=P), 0.0)
    beta_k = np.maximum(a + np.bincount(ln.pj, weights=(ln.lam3 - 1.0) * x[col_c(np.arange(R))], minlength=P), 0.0)
    return a, beta_k, x[n + 1 + J.size:n + 1 + J.size + R]


def sample_words(rng, model: WordModel, cand: Candidates, beta: float = 1.0, amw: float = 1.0):
    """Draw one path and segmentation of an utterance, exactly, given the other utterances.

    Returns the indices into ``cand`` of the words, in order. The weight of a word k after the
    history (i, j) is exp(beta·amw·ac_k) p(k | i, j) (a bigram: p(k | j)). ``forward`` sums over
    everything; backward, the predecessor j of word k, which is followed by w, has weight
    alpha(j, k) p(w | j, k), alpha(j, k) = E_k (p(k | j) beta_j + sum_i alpha(i, j) d3_ijk).
    """
    n = cand.viterbi.size
    if n == 1:
        return []
    ln = links(model, cand)
    a, b, alpha_pair = forward(cand, ln, beta, amw)
    s, t = cand.start, cand.inverse
    into2: dict[int, list[tuple[int, float]]] = {}
    for jj, kk, dl in zip(ln.j2.tolist(), ln.k2.tolist(), ln.d2.tolist()):
        into2.setdefault(kk, []).append((jj, dl))
    into3: dict[int, list[tuple[int, float]]] = {}
    for pp, kk, dl in zip(ln.tp.tolist(), ln.tk.tolist(), ln.d3.tolist()):
        if pp >= 0:
            into3.setdefault(kk, []).append((int(ln.pj[pp]), alpha_pair[pp] * dl))
    pairs_into: dict[int, list[tuple[int, int]]] = {}
    for p, (ii, jj) in enumerate(zip(ln.pi.tolist(), ln.pj.tolist())):
        pairs_into.setdefault(jj, []).append((ii, p))
    d3_of = {(pp, kk): dl for pp, kk, dl in zip(ln.tp.tolist(), ln.tk.tolist(), ln.d3.tolist())}
    bl = b * ln.lam
    fin = slice(cand.offsets[n], cand.offsets[n + 1])
    w = fin.start + _pick(rng, a[fin])
    after = -1  # the word that follows w (none after EOS)
    out = []
    while s[w] != 0:
        lo, hi = cand.offsets[s[w]], cand.offsets[s[w] + 1]
        weights = bl[lo:hi] * ln.p1[t[w]]
        for jj, dl in into2.get(int(w), ()):
            if jj >= 0:
                weights[jj - lo] += b[jj] * dl
        for jj, g in into3.get(int(w), ()):
            weights[jj - lo] += g
        if after >= 0 and int(w) in pairs_into:
            # p(after | j, w) / p(after | w): 1 unless (j, w) is a seen trigram context
            p2 = ln.lam[w] * ln.p1[t[after]] + sum(dl for jj, dl in into2.get(after, ()) if jj == w)
            for jj, p in pairs_into[int(w)]:
                if jj >= 0:
                    weights[jj - lo] *= ln.lam3[p] + d3_of.get((p, after), 0.0) / p2
        after, w = int(w), lo + _pick(rng, weights)
        out.append(w)
    out.reverse()
    return out


def best_words(model: WordModel, cand: Candidates, amw: float = 1.0):
    """The most probable path and segmentation of an utterance given the other utterances:
    max-product over the states (previous word j, word k), in log space, node by node. The max
    over the history factorizes as the sum does: v(j, k) = amw·ac_k + max(log p(k | j) + U_j,
    the seen trigrams (i, j, k)), with U_j = max_i v(i, j) + log lam3_ij."""
    n = cand.viterbi.size
    if n == 1:
        return []
    ln = links(model, cand)
    s, t, off = cand.start, cand.inverse, cand.offsets
    P = s.size
    count = np.where(s == 0, 1, off[s + 1] - off[s])  # predecessors of each word (BOS alone at 0)
    first = np.concatenate([[0], np.cumsum(count)])
    k_of = np.repeat(np.arange(P), count)
    j_of = np.where(s[k_of] == 0, -1, off[s[k_of]] + np.arange(k_of.size) - first[k_of])
    state = lambda j, k: first[k] + np.where(j >= 0, j - off[s[k]], 0)  # noqa: E731
    # arrays over the words get BOS appended, so that j = -1 reads it
    p2 = np.append(ln.lam, ln.lam_bos)[j_of] * ln.p1[t[k_of]]
    p2[state(ln.j2, ln.k2)] += ln.d2
    log_lam3 = np.zeros(k_of.size)
    log_lam3[state(ln.pi, ln.pj)] = np.log(ln.lam3)
    # each seen trigram (i, j, k) offers the state (j, k) the predecessor i
    t_prev = _take(ln.pj, ln.tp, -1)
    t_target = state(t_prev, ln.tk)
    t_source = np.where(ln.tp >= 0, state(_take(ln.pi, ln.tp, -1), np.maximum(t_prev, 0)), -1)
    t_lam = _take(ln.lam3, ln.tp, ln.beta_bos)
    t_node = cand.end[ln.tk]
    V = np.full(k_of.size, -np.inf)
    back = np.full(k_of.size, -1)
    U = np.full(P + 1, -np.inf)
    U[P] = np.log(ln.beta_bos)
    U_arg = np.full(P + 1, -1)
    for node in range(1, n + 1):
        lo, hi = first[off[node]], first[off[node + 1]]
        if lo == hi:
            continue
        j = j_of[lo:hi]
        V[lo:hi] = np.log(p2[lo:hi]) + U[j]
        back[lo:hi] = U_arg[j]
        for z in np.flatnonzero(t_node == node):
            v = (V[t_source[z]] if ln.tp[z] >= 0 else 0.0) + np.log(t_lam[z] * p2[t_target[z]] + ln.d3[z])
            if v > V[t_target[z]]:
                V[t_target[z]], back[t_target[z]] = v, (ln.pi[ln.tp[z]] if ln.tp[z] >= 0 else -1)
        V[lo:hi] += amw * cand.ac[k_of[lo:hi]]
        u = V[lo:hi] + log_lam3[lo:hi]
        seg = first[off[node]:off[node + 1]] - lo  # the states of each word k are contiguous
        U[off[node]:off[node + 1]] = np.maximum.reduceat(u, seg)
        top = np.minimum.reduceat(np.where(u == np.repeat(U[off[node]:off[node + 1]], np.diff(np.append(seg, u.size))),
                                           np.arange(u.size), u.size), seg)
        U_arg[off[node]:off[node + 1]] = j[top]
    lo, hi = first[off[n]], first[off[n + 1]]
    z = lo + int(np.argmax(V[lo:hi]))
    out = []
    while j_of[z] >= 0:
        out.append(int(j_of[z]))
        z = state(back[z], j_of[z])
    return out[::-1]


def _pick(rng, weights) -> int:
    cum = np.cumsum(np.maximum(weights, 0.0))
    return min(int(np.searchsorted(cum, rng.random() * cum[-1], side="right")), cum.size - 1)


def _rng(key) -> np.random.Generator:
    return np.random.default_rng(np.asarray(jax.random.bits(key, (4,), jnp.uint32)))


def gibbs(key, lattices: Sequence[Lattice], iterations: int = 100, *, amw: float = 1.0,
          max_word: int = 8, beam: float = 6.0, anneal: int | None = None, beta0: float = 0.3,
          resample: bool = True, decode: bool = True, word_order: int = 2, char_order: int = 2,
          poisson: bool = False):
    """latticelm's blocked Gibbs sampler; returns each utterance's words (syllable tuples).

    ``word_order`` / ``char_order``: n of the word n-gram and of the syllable n-gram spelling model;
    ``poisson``: NPYLM's Poisson correction of the new words' length.

    ``decode``: after the last sweep, each utterance gets its most probable path and
    segmentation given the others (``best_words``) instead of its last sample.
    """
    rng = _rng(key)
    check_orders(word_order, char_order, poisson)
    cands, types = candidates(lattices, max_word, beam, char_order)
    model = WordModel(types, word_order, char_order, poisson)
    anneal = max(1, iterations // 3) if anneal is None else anneal
    current: list[list[int]] = [[] for _ in cands]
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
    ``resample``, ``decode``, ``word_order``, ``char_order``, ``poisson``).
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
    return bag_of_words(words)


def bag_of_words(words) -> Segmentation:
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
