"""One utterance's exact draw of words, compiled: the language model's factors over its candidate
words, the bigrams other utterances have seen, forward filtering and backward sampling.

Why compiled (numba) and not numpy or JAX: a blocked Gibbs sweep draws the utterances one after
another, each given the counts the previous draw left, so the work is a chain of small,
data-dependent loops (a thousand candidate words, a few hundred seen bigrams, a walk back through
the nodes). numpy spent its time in ~40 calls of a few microseconds each per draw, and a JAX
program would pay its dispatch and a recompile for every lattice shape. Compiled, a draw on the
real Julius lattices (~1,200 candidates each) takes 40-60 us against 350 us in numpy, and ~140 us
against ~400 us while the acoustics are annealed (each merged candidate's paths are then weighed
one by one: docs/log.md); the seating stays in Python (``pitman_yor``), where the hierarchy's
tables come and go.

A restaurant level is passed as a tuple: dense ``(c, t, c_total, t_total, d, theta)`` (a context
row of ``c``/``t`` per context), or for the word bigram, whose pairs are sparse, ``(slot_h,
slot_w, slot_c, slot_t, c_total, t_total, d, theta)`` (``Restaurants.served``'s slots).
"""

from __future__ import annotations

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True)


@_jit
def factors(types, cell_h, cell_s, spelling, inverse, eos_lo, eos_hi, unigram, bigram, word1,
            word2, uniform, eos_base):
    """p1 of the utterance's types and EOS [Q+1], the back-off weights lambda of its contexts (types
    and BOS) [Q+1], lambda of each word [P] (1 for EOS, which nothing follows), and log p0 of the
    types and EOS [Q+1] (``npylm`` gives the formulas)."""
    uc, ut, uC, uT, ud, uth = unigram
    bc, bt, bC, bT, bd, bth = bigram
    w1c, w1t, w1C, w1T, w1d, w1th = word1
    w2C, w2T, w2d, w2th = word2[4], word2[5], word2[6], word2[7]
    z = cell_h.size
    log_cell = np.zeros(z + 1)  # the padding cell (index z) scores 0
    for i in range(z):
        h, s = cell_h[i], cell_s[i]
        pu = (uc[0, s] - ud * ut[0, s] + (uth + ud * uT[0]) * uniform) / (uth + uC[0])
        log_cell[i] = math.log((bc[h, s] - bd * bt[h, s] + (bth + bd * bT[h]) * pu) / (bth + bC[h]))
    q1 = types.size
    log_p0 = np.empty(q1)
    p1 = np.empty(q1)
    lam_ctx = np.empty(q1)
    for q in range(q1):
        if q < q1 - 1:
            lp = math.log1p(-eos_base)
            for m in range(spelling.shape[1]):
                lp += log_cell[spelling[q, m]]
        else:
            lp = math.log(eos_base)
        log_p0[q] = lp
        w = types[q]
        p1[q] = (w1c[0, w] - w1d * w1t[0, w] + (w1th + w1d * w1T[0]) * math.exp(lp)) / (w1th + w1C[0])
        lam_ctx[q] = (w2th + w2d * w2T[w]) / (w2th + w2C[w])
    lam = np.empty(inverse.size)
    for p in range(inverse.size):
        lam[p] = 1.0 if eos_lo <= p < eos_hi else lam_ctx[inverse[p]]
    return p1, lam_ctx, lam, log_p0


@_jit
def seen_pairs(types, start, by_type, type_offsets, end_code, end_order, word2):
    """The word bigrams of the utterance the model has seen, as word pairs (j, k) with end_j =
    start_k (j = -1: BOS), and their own part of p(k | j), (c - d t) / (theta + C)."""
    none = np.zeros(0, np.int64)
    m = _walk_pairs(types, start, by_type, type_offsets, end_code, end_order, word2, none, none, np.zeros(0))
    j, k, delta = np.empty(m, np.int64), np.empty(m, np.int64), np.empty(m)
    _walk_pairs(types, start, by_type, type_offsets, end_code, end_order, word2, j, k, delta)
    return j, k, delta


@_jit
def _walk_pairs(types, start, by_type, type_offsets, end_code, end_order, word2, j, k, delta):
    """Count the seen word pairs; with room in ``j``, ``k``, ``delta`` (a first call counted
    them), write them too."""
    slot_h, slot_w, slot_c, slot_t, w2C, _, d, theta = word2
    q = types.size - 1
    m = 0
    for slot in range(slot_h.size):
        if slot_c[slot] == 0:  # a free slot
            continue
        h, w = slot_h[slot], slot_w[slot]
        v_loc = min(np.searchsorted(types, h), q)
        w_loc = min(np.searchsorted(types, w), q)
        if types[v_loc] != h or types[w_loc] != w:  # both must be types of this utterance
            continue
        own = (slot_c[slot] - d * slot_t[slot]) / (theta + w2C[h])
        for i in range(type_offsets[w_loc], type_offsets[w_loc + 1]):
            word = by_type[i]
            if v_loc == q:  # after BOS: the word must start the utterance
                if start[word] == 0:
                    if m < j.size:
                        j[m], k[m], delta[m] = -1, word, own
                    m += 1
                continue
            code = start[word] * (q + 1) + v_loc  # the words of type v_loc ending where it starts
            for r in range(np.searchsorted(end_code, code), np.searchsorted(end_code, code, "right")):
                if m < j.size:
                    j[m], k[m], delta[m] = end_order[r], word, own
                m += 1
    return m


@_jit
def word_scores(scale, ac, best_ac, member_of, member_ac, real):
    """[P] each candidate's log acoustic weight at ``scale`` (inverse temperature × weight): the
    log of the sum over its paths of exp(scale · path score), as without merging. ``ac`` holds
    that at scale 1; the first ``real`` candidates are words (their paths ``member_of`` /
    ``member_ac``, none where nothing was merged), the rest the EOS pseudo-words."""
    score = scale * ac
    if member_of.size and scale != 1.0:
        acc = np.zeros(real)
        for m in range(member_of.size):
            acc[member_of[m]] += math.exp(scale * (member_ac[m] - best_ac[member_of[m]]))
        for p in range(real):
            score[p] = scale * best_ac[p] + math.log(acc[p])
    return score


@_jit
def _pick(u, weights, lo, hi):
    """Index in lo:hi drawn proportionally to ``weights[lo:hi]`` (negatives as 0) by uniform ``u``."""
    total = 0.0
    for i in range(lo, hi):
        total += max(weights[i], 0.0)
    r, acc = u * total, 0.0
    for i in range(lo, hi):
        acc += max(weights[i], 0.0)
        if acc > r:
            return i
    return hi - 1


@_jit
def draw(u, scale, nats, start, end, inverse, offsets, ac, best_ac, member_of, member_ac, viterbi,
         depth, p1, lam_bos, lam, j, k, delta):
    """Forward filtering over the states (node, last word) and backward sampling: the indices of
    the drawn words, in order. ``u``: a uniform per pick (at least ``viterbi.size`` of them).

    The weight of word k after word j is exp(scale ac_k) p(k | j) with p(k | j) = lambda_j p1(k) +
    delta_jk, delta non-zero only for the seen bigrams. So alpha_k = E_k (p1(k) A(start_k) +
    sum over seen j of delta_jk alpha_j), A(n) = sum of lambda_j alpha_j over the words ending at
    n (A(0) = lambda of BOS): one pass over the nodes in order. ``phi`` is a node potential that
    keeps the sums near 1 and cancels out of every draw; merged candidates weigh their paths at
    this ``scale`` one by one (``word_scores``)."""
    n = viterbi.size
    n_words = start.size
    real = offsets[n]
    score = word_scores(scale, ac, best_ac, member_of, member_ac, real)
    phi = np.empty(n + 1)
    for node in range(n):
        phi[node] = scale * viterbi[node] - nats * depth[node]
    phi[n] = -np.inf
    for p in range(real, n_words):
        phi[n] = max(phi[n], phi[start[p]] + score[p])
    # the seen bigrams into each word (a counting sort by k)
    into = np.zeros(n_words + 1, np.int64)
    for m in range(k.size):
        into[k[m] + 1] += 1
    for p in range(n_words):
        into[p + 1] += into[p]
    fill = into[:-1].copy()
    order = np.empty(k.size, np.int64)
    for m in range(k.size):
        order[fill[k[m]]] = m
        fill[k[m]] += 1
    alpha = np.zeros(n_words)
    A = np.zeros(n + 1)
    A[0] = lam_bos
    for node in range(1, n + 1):
        for p in range(offsets[node], offsets[node + 1]):
            value = p1[inverse[p]] * A[start[p]]
            for i in range(into[p], into[p + 1]):
                m = order[i]
                value += delta[m] * (1.0 if j[m] < 0 else alpha[j[m]])
            alpha[p] = max(math.exp(score[p] + phi[start[p]] - phi[end[p]]) * value, 0.0)
            A[node] += lam[p] * alpha[p]
    path = np.empty(n, np.int64)
    w = _pick(u[0], alpha, real, n_words)
    count = 0
    weights = np.empty(n_words)
    while start[w] != 0:
        lo, hi = offsets[start[w]], offsets[start[w] + 1]
        factor = p1[inverse[w]] if into[w + 1] > into[w] else 1.0  # p1(w) is common to all j
        for i in range(lo, hi):
            weights[i] = lam[i] * alpha[i] * factor
        for i in range(into[w], into[w + 1]):
            m = order[i]
            if j[m] >= 0:
                weights[j[m]] += alpha[j[m]] * delta[m]
        w = _pick(u[count + 1], weights, lo, hi)
        path[count] = w
        count += 1
    return path[:count][::-1].copy()
