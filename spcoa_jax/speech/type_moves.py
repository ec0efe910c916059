"""Type-based split/merge moves for word segmentation (Liang, Jordan & Klein 2010), run between
the blocked sweeps of ``segment.gibbs``.

Why: a blocked draw of one utterance cannot undo a word type that many utterances share
(``konobasho``): the other utterances keep the merged type's counts, so the merge stays cheap.
A type move changes every occurrence at once.

The move. A *site* is a boundary inside a word token (a word of K syllables has K - 1) or a pair
of adjacent word tokens whose lengths sum to at most ``max_word``; Sigma(x) is the set of all sites
of the state x. A site names a split ``w -> a c`` (the word ``w``, its prefix ``a`` and suffix ``c``).
Draw a site uniformly from Sigma(x); the proposal x' = f(x) splits every token of ``w`` into
``a c`` and merges every adjacent pair ``a c`` into ``w``. A token is a candidate word between
two nodes (its paths summed, ``candidates.candidates``), so a split cuts it at the node its best
path reaches after ``a``'s syllables, and a merge joins the two words' outer nodes. f is an
involution (it is checked; where it is not, as with overlapping pairs ``a a a`` or a pair cut
elsewhere than at the merged word's best path, or where a piece is no candidate word of its
utterance, the move is rejected). With m(x) the number of sites of x that name (w, a, c), the
proposal probability is m(x) / |Sigma(x)|, so the Metropolis-Hastings ratio is

    pi(x') m(x') |Sigma(x)| / (pi(x) m(x) |Sigma(x')|),

where pi is the joint probability of the affected utterances' words given the others': the
language model's, times each word's acoustic weight at the sweep's inverse temperature
(``candidates.word_scores``; a word and its two pieces sum over different paths).

What pi is here. The model keeps explicit Pitman-Yor seatings (``npylm.WordModel``), so the
chain's state is (words, seating). The affected utterances' customers are removed, last first
(a table chosen by size: by exchangeability, a draw of which customers were theirs); the log
predictive of each just after its removal adds up to log p(x_A, S_A | S_-A) - log q(S_A | x_A,
S_-A), q being the sequential seating of ``add``. Adding the proposal's words with ``add`` draws
S'_A from q and gives the same quantity for (x'_A, S'_A). That makes the move Metropolis-Hastings
on (x_A, S_A) with the proposal f(x) × q (the seating proposed as in particle MCMC, Andrieu,
Doucet & Holenstein 2010): exact on the joint of words and seating, with no plug-in estimate of
the current state's probability, because a rejection restores the exact earlier seating
(``WordModel.undo``). Two conventions of the whole sampler stay as they are: a word's base
measure p0 is read at the spelling model's seating before its syllables are seated (NPYLM), and
the blocked draw scores an utterance's words at the others' seating (latticelm), not sequentially.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from spcoa_jax.speech.candidates import pack, word_scores
from spcoa_jax.speech.npylm import WordModel


class _Lookup(NamedTuple):
    """An utterance's candidate words by sorted codes: of (start, end, type), and of (start, type,
    end) (so that the words of one type from one node form a range)."""
    by_ends: np.ndarray
    at_ends: np.ndarray   # the word of each ``by_ends`` code
    by_start: np.ndarray
    at_start: np.ndarray  # the word of each ``by_start`` code


def _draw(rng, log_p: np.ndarray) -> int:
    """An index drawn with probabilities ``exp(log_p)`` (normalized)."""
    return min(int(np.searchsorted(np.cumsum(np.exp(log_p)), rng.random(), side="right")), log_p.size - 1)


class TypeMoves:
    """Type moves over utterances' ``Candidates`` (from ``candidates.candidates``) and their type table."""

    def __init__(self, cands: Sequence, types: np.ndarray, max_word: int):
        self.cands, self.max_word = cands, max_word
        self.length = np.append((types >= 0).sum(1), 0)  # syllables of each type; EOS (W) has none
        self.types = types
        self._codes = pack(types)  # sorted: ``candidates`` made the types by np.unique of them
        self._lookup: dict[int, _Lookup] = {}  # per utterance: ``_tables``
        self._scores: dict[int, tuple[float, np.ndarray]] = {}  # per utterance: scale, word_scores
        self._types_of: dict[int, set] = {}  # each utterance's word types, as of ``sites``
        self.proposed = self.accepted = 0

    def sites(self, u: int, words: Sequence[int]) -> int:
        """|Sigma| of one utterance's words (candidate indices); call it whenever they change."""
        self._types_of[u] = set(self.cands[u].wtype[list(words)].tolist())
        return self._sites(u, words)

    def step(self, rng, model: WordModel, current: list[list[int]], site_counts: np.ndarray,
             scale: float = 1.0) -> bool:
        """One proposal, accepted or not by MH; ``current`` (each utterance's words) and
        ``site_counts`` (each one's ``sites``, |Σ|) are updated in place when it is accepted.
        ``scale``: the acoustic weight times the inverse temperature of the sweep."""
        total = int(site_counts.sum())
        if total == 0:
            return False
        self.proposed += 1
        u = min(int(np.searchsorted(np.cumsum(site_counts), rng.random() * total, side="right")),
                site_counts.size - 1)
        proposal = self.propose(current, site_counts, u, int(rng.integers(site_counts[u])), rng,
                                scale)
        if proposal is None:
            return False
        new, log_hastings = proposal
        affected = sorted(new)
        log_acoustic = sum(self._acoustic(v, scale, new[v]) - self._acoustic(v, scale, current[v])
                           for v in affected)
        model.begin()
        log_old = sum(model.remove(rng, self._wtypes(v, current[v]), score=True) for v in reversed(affected))
        log_new = sum(model.add(rng, self._wtypes(v, new[v]), score=True) for v in affected)
        if math.log(rng.random()) < log_new - log_old + log_acoustic + log_hastings:
            model.commit()
            for v in affected:
                current[v], site_counts[v] = new[v], self.sites(v, new[v])
            self.accepted += 1
            return True
        model.undo()
        return False

    def propose(self, current: Sequence[Sequence[int]], site_counts: np.ndarray, u: int, r: int,
                rng=None, scale: float = 1.0):
        """The proposal named by site ``r`` of utterance ``u``: ({utterance: its new words} for
        the utterances it changes, log T(x | x') - log T(x' | x)), or None where it is rejected
        outright (no such types, not an involution, a piece not a word of its lattice). ``rng``
        draws where a split cuts a word of several paths (``_cuts``; None where every word has
        one cut), at the acoustic ``scale``."""
        named = self._name(u, current[u], r)
        if named is None:
            return None
        new, m_old, m_new, total_new, log_cuts = {}, 0, 0, int(site_counts.sum()), 0.0
        w, a, c = named
        for v, words in enumerate(current):
            seen = self._types_of.get(v, ())
            if w not in seen and (a not in seen or c not in seen):
                continue
            m = self._count(v, words, *named)
            if m == 0:
                continue
            forward = self._swap(v, words, *named, scale, rng=rng)
            if forward is None:
                return None
            swapped, merged_at, log_q = forward
            back = self._swap(v, swapped, *named, scale, cuts=merged_at)
            if back is None or back[0] != list(words):
                return None
            new[v] = swapped
            m_old, m_new = m_old + m, m_new + self._count(v, swapped, *named)
            total_new += self._sites(v, swapped) - int(site_counts[v])
            log_cuts += back[2] - log_q
        return new, math.log(m_new * int(site_counts.sum()) / (m_old * total_new)) + log_cuts

    def _sites(self, u: int, words) -> int:
        k = self.length[self.cands[u].wtype[list(words)]]
        return int((k - 1).sum() + (k[:-1] + k[1:] <= self.max_word).sum()) if k.size else 0

    def _wtypes(self, u: int, words) -> list[int]:
        return self.cands[u].wtype[list(words)].tolist()

    def _name(self, u: int, words: Sequence[int], r: int):
        """(w, a, c) type ids of site ``r`` of utterance ``u`` (boundaries first, then pairs), or
        None where ``w`` or a piece is no type at all."""
        cand = self.cands[u]
        t = cand.wtype[list(words)]
        k = self.length[t]
        for i, ki in enumerate(k):
            if r < ki - 1:
                syl = self._spelling(int(t[i]))
                a, c = self._id(syl[:r + 1]), self._id(syl[r + 1:])
                return (int(t[i]), a, c) if a >= 0 and c >= 0 else None
            r -= ki - 1
        for i in range(k.size - 1):
            if k[i] + k[i + 1] <= self.max_word:
                if r == 0:
                    a, c = self._spelling(int(t[i])), self._spelling(int(t[i + 1]))
                    w = self._id(np.concatenate([a, c]))
                    return (w, int(t[i]), int(t[i + 1])) if w >= 0 else None
                r -= 1
        raise AssertionError("site index beyond the utterance's sites")

    def _spelling(self, w: int) -> np.ndarray:
        return self.types[w, :self.length[w]]

    def _id(self, syl: np.ndarray) -> int:
        """Type id of a syllable sequence, -1 when no lattice has it."""
        if syl.size == 0 or syl.size > self.max_word:
            return -1
        code = int(pack(syl))
        k = int(np.searchsorted(self._codes, code))
        return k if k < self._codes.size and self._codes[k] == code else -1

    def _count(self, u: int, words, w: int, a: int, c: int) -> int:
        """m: the sites of ``words`` that name (w, a, c)."""
        t = self.cands[u].wtype[list(words)]
        return int((t == w).sum() + ((t[:-1] == a) & (t[1:] == c)).sum())

    def _swap(self, u: int, words, w: int, a: int, c: int, scale: float, rng=None, cuts=None):
        """f: every ``w`` split into ``a c``, every pair ``a c`` merged into ``w``, left to right:
        (the new words, {(start, end) of each merged word: the node its pair met at}, the log
        probability of the cuts drawn). A split cuts where ``cuts`` says, else at a node drawn by
        ``_cuts``. None when a piece is not a candidate word of the utterance."""
        cand = self.cands[u]
        t = cand.wtype[list(words)].tolist()
        out, merged_at, log_q, i = [], {}, 0.0, 0
        while i < len(words):
            k = words[i]
            if t[i] == w:
                s, e = int(cand.start[k]), int(cand.end[k])
                nodes, log_p = self._cuts(u, s, e, a, c, scale)
                if cuts is not None:  # the reverse of a merge: the cut its pair met at
                    at = np.flatnonzero(nodes == cuts.get((s, e), -1))
                    pick = int(at[0]) if at.size else None
                else:
                    pick = _draw(rng, log_p) if nodes.size > 1 else 0 if nodes.size else None
                if pick is None:
                    return None
                cut = int(nodes[pick])
                out += [self._word(u, s, cut, a), self._word(u, cut, e, c)]
                log_q += float(log_p[pick])
                i += 1
            elif i + 1 < len(words) and t[i] == a and t[i + 1] == c:
                s, e = int(cand.start[k]), int(cand.end[words[i + 1]])
                merged = self._word(u, s, e, w)
                if merged is None:
                    return None
                out.append(merged)
                merged_at[s, e] = int(cand.end[k])
                i += 2
            else:
                out.append(k)
                i += 1
        return out, merged_at, log_q

    def _cuts(self, u: int, start: int, end: int, a: int, c: int, scale: float):
        """Where a word from node ``start`` to ``end`` may be cut into ``a c``: the nodes where a
        candidate ``a`` from ``start`` meets a candidate ``c`` to ``end``, and the log probability
        of each, proportional to the two pieces' acoustic weight at ``scale``."""
        cand, width = self.cands[u], self.length.size + 1
        lo = (start * width + a) * (cand.viterbi.size + 1)
        table = self._tables(u)
        pieces = table.at_start[np.searchsorted(table.by_start, lo):
                                np.searchsorted(table.by_start, lo + cand.viterbi.size + 1)]
        nodes, weights = [], []
        score = self._word_scores(u, scale)
        for k in pieces:
            rest = self._word(u, int(cand.end[k]), end, c)
            if rest is not None:
                nodes.append(int(cand.end[k]))
                weights.append(score[k] + score[rest])
        weights = np.array(weights)
        if weights.size:
            weights -= weights.max() + math.log(np.exp(weights - weights.max()).sum())
        return np.array(nodes, np.int64), weights

    def _tables(self, u: int) -> "_Lookup":
        """Utterance ``u``'s candidate words looked up by (start, end, type) and by (start, type,
        end)."""
        table = self._lookup.get(u)
        if table is None:
            cand = self.cands[u]
            n, width = cand.viterbi.size + 1, self.length.size + 1
            real = cand.offsets[n - 1]  # the EOS pseudo-words come last
            start, end, wt = cand.start[:real], cand.end[:real], cand.wtype[:real]
            code = (start * n + end) * width + wt
            order = np.argsort(code)
            code2 = (start * width + wt) * n + end
            order2 = np.argsort(code2)
            table = self._lookup[u] = _Lookup(code[order], order, code2[order2], order2)
        return table

    def _word(self, u: int, start: int, end: int, w: int):
        """The candidate word of type ``w`` of utterance ``u`` from node ``start`` to ``end``, or
        None."""
        table = self._tables(u)
        code = (int(start) * (self.cands[u].viterbi.size + 1) + int(end)) * (self.length.size + 1) + int(w)
        k = int(np.searchsorted(table.by_ends, code))
        return int(table.at_ends[k]) if k < table.by_ends.size and table.by_ends[k] == code else None

    def _acoustic(self, u: int, scale: float, words) -> float:
        """The summed log acoustic weight of ``words`` at ``scale``."""
        return float(self._word_scores(u, scale)[list(words)].sum())

    def _word_scores(self, u: int, scale: float) -> np.ndarray:
        """``candidates.word_scores`` of utterance ``u``, kept while the scale stays."""
        cached = self._scores.get(u)
        if cached is None or cached[0] != scale:
            cached = self._scores[u] = (scale, word_scores(self.cands[u], scale))
        return cached[1]
