"""Candidate words of an utterance's lattice: every path of 1..max_word syllable arcs within a
beam of the best path of its start and length, the same word's paths between the same two
nodes merged into one candidate, and the tables the word draw (``segment.sample_words``) and the
type moves (``type_moves``) look words up by.

Nodes are the lattice's word boundaries only (its start, its final nodes and where a candidate
begins or ends; not the nodes inside a recognizer's arc of several syllables), renumbered in
order: the states of the forward pass.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech import ffbs
from spcoa_jax.speech.lattice import Lattice
from spcoa_jax.speech.npylm import PAD_CELL, spelling_pairs
from spcoa_jax.speech.syllables import S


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
    arcs: np.ndarray      # [P, max_word] the arcs of each word's best path (lattice indices), -1 padded
    best_ac: np.ndarray   # [P] the best path's summed log-score (``ac`` sums over paths: merged)
    member_of: np.ndarray | None  # [M] the candidate of each merged path (None: nothing merged)
    member_ac: np.ndarray | None  # [M] and that path's summed log-score
    arc_dst: np.ndarray   # [A] the node each lattice arc ends at, as a state (-1: none there)


def _enumerate(lat: Lattice, max_word: int, beam: float, whole_arcs: bool = True):
    """All paths of 1..max_word arcs: (start, end, ac, code [P]: the syllables packed as
    ``_BASE`` says, arcs [P, max_word]: the arcs' indices in ``lat``, -1 padded). ``whole_arcs``: no
    path starts or ends at a ``joined`` node (inside a recognizer's multi-syllable arc).

    Level k extends level k-1 by one arc and keeps a pointer to its parent; the arcs are read
    back along the pointers once, for the paths kept (a real lattice has ~13,000 of them)."""
    order = np.argsort(lat.src, kind="stable")
    src, dst, lab, sc = lat.src[order], lat.dst[order], lat.label[order], lat.score[order].astype(float)
    outdeg = np.bincount(src, minlength=lat.n_nodes)
    first = np.concatenate([[0], np.cumsum(outdeg)[:-1]])
    arc = np.arange(src.size)
    if whole_arcs and lat.joined is not None:  # a path's start never changes: drop those inside
        arc = arc[~lat.joined[src]]
    start, end, ac, code = src[arc], dst[arc], sc[arc], lab[arc].astype(np.int64) + 1
    levels = [(start, end, ac, code, arc, None)]
    for k in range(1, max_word):
        n = outdeg[end]
        if n.sum() == 0:
            break
        parent = np.repeat(np.arange(end.size), n)
        arc = first[end[parent]] + np.arange(parent.size) - np.repeat(np.cumsum(n) - n, n)
        start, end, ac = start[parent], dst[arc], ac[parent] + sc[arc]
        code = code[parent] + (lab[arc].astype(np.int64) + 1) * _BASE ** k
        best = np.full(lat.n_nodes, -np.inf)
        np.maximum.at(best, start, ac)
        # pruned level by level, so every prefix of a kept path is kept (a type move's split needs it)
        keep = ac >= best[start] - beam
        levels.append((start[keep], end[keep], ac[keep], code[keep], arc[keep], parent[keep]))
        start, end, ac, code = levels[-1][:4]
    out = []
    for k, (start, end, ac, code, arc, _) in enumerate(levels):
        rows = np.flatnonzero(~lat.joined[end]) if whole_arcs and lat.joined is not None else np.arange(end.size)
        arcs = np.full((rows.size, max_word), -1, np.int64)
        at = rows
        for level in range(k, -1, -1):  # back along the parents
            arcs[:, level] = order[levels[level][4][at]]
            if level:
                at = levels[level][5][at]
        out.append((start[rows], end[rows], ac[rows], code[rows], arcs))
    return [np.concatenate(x) for x in zip(*out)]


_BASE = S + 2
"""A word's syllables s_0 … s_K pack into sum (s_k + 1) · _BASE^k (0: no syllable): an exact int64
for words of up to 9 syllables, and sorted as the rows reversed (most significant syllable last)."""


def pack(rows: np.ndarray) -> np.ndarray:
    """[..., K] words as syllable ids (-1 padded) -> [...] their ``_BASE`` codes."""
    return ((rows + 1) * _BASE ** np.arange(rows.shape[-1])).sum(-1)


def _unpack(code: np.ndarray, max_word: int) -> np.ndarray:
    """[P] packed words -> [P, max_word] syllable ids, -1 padded."""
    return (code[:, None] // _BASE ** np.arange(max_word)) % _BASE - 1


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
    """log sum over each candidate's paths of exp(scale * their log-score) (merging, at scale 1)."""
    return scale * best + np.log(np.bincount(member_of, weights=np.exp(scale * (member_ac - best[member_of])),
                                             minlength=best.size))


def word_scores(cand: Candidates, scale: float) -> np.ndarray:
    """[P] each candidate's log acoustic weight at inverse temperature × weight ``scale``: the
    log of the sum over its paths of exp(scale · path score), as without merging
    (``ffbs.word_scores``, which the draw uses too)."""
    members = (np.zeros(0, np.int64), np.zeros(0)) if cand.member_of is None else (cand.member_of, cand.member_ac)
    return ffbs.word_scores(scale, cand.ac, cand.best_ac, *members, cand.offsets[-2])


def candidates(lattices: Sequence[Lattice], max_word: int = 8, beam: float = 6.0,
               whole_arcs: bool = True, merge: bool = True):
    """Every utterance's ``Candidates`` and the shared table of word types [W, max_word].

    ``merge``: paths of the same word between the same nodes are one candidate (``_merge_paths``);
    the draws stay exact (``word_scores``)."""
    if _BASE ** max_word >= 2 ** 63:
        raise SpcoaError(f"max_word {max_word} is too long: words of up to 9 syllables pack into "
                         "one int64", key="max_word")
    paths = [_enumerate(l, max_word, beam, whole_arcs) for l in lattices]
    code = np.concatenate([p[3] for p in paths]) if paths else np.zeros(0, np.int64)
    unique, inverse = np.unique(code, return_inverse=True)
    types = _unpack(unique, max_word)
    n_types = types.shape[0]
    pairs = spelling_pairs(types)
    out, offset = [], 0
    for lat, (start, end, ac, _, arcs) in zip(lattices, paths):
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
                              code[end_order], end_order, arcs, best_ac, member_of, member_ac,
                              _state_of(kept, lat.dst)))
    return out, types


def _state_of(kept: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Lattice nodes as states (indices into the sorted ``kept``), -1 where a node is none."""
    at = np.minimum(np.searchsorted(kept, nodes), kept.size - 1)
    return np.where(kept[at] == nodes, at, -1)
