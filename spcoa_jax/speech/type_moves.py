"""Type-based split/merge moves for word segmentation (Liang, Jordan & Klein 2010), run between
the blocked sweeps of ``segment.gibbs``.

Why: a blocked draw of one utterance cannot undo a word type that many utterances share
(``konobasho``): the other utterances keep the merged type's counts, so the merge stays cheap.
A type move changes every occurrence at once.

The move. A *site* is a boundary inside a word token (a word of K syllables has K - 1) or a pair
of adjacent word tokens whose lengths sum to at most ``max_word``; Sigma(x) is the set of all sites
of the state x. A site names a split ``w -> a c`` (the word ``w``, its prefix ``a`` and suffix ``c``).
Draw a site uniformly from Sigma(x); the proposal x' = f(x) splits every token of ``w`` into
``a c`` and merges every adjacent pair ``a c`` into ``w``, along the same lattice arcs, so the
paths and their acoustic scores do not change. f is an involution (it is checked; where it is
not, as with overlapping pairs ``a a a``, or where a piece is no candidate word of its utterance,
the move is rejected). With m(x) the number of sites of x that name (w, a, c), the proposal
probability is m(x) / |Sigma(x)|, so the Metropolis-Hastings ratio is

    pi(x') m(x') |Sigma(x)| / (pi(x) m(x) |Sigma(x')|),

where pi is the language model's joint probability of the affected utterances' words given the
others'.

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
from typing import Sequence

import numpy as np

from spcoa_jax.speech.npylm import WordModel
from spcoa_jax.speech.syllables import S


class TypeMoves:
    """Type moves over utterances' ``Candidates`` (from ``segment.candidates``) and their type table."""

    def __init__(self, cands: Sequence, types: np.ndarray, max_word: int):
        self.cands, self.max_word = cands, max_word
        self.length = np.append((types >= 0).sum(1), 0)  # syllables of each type; EOS (W) has none
        self._radix = (S + 2) ** np.arange(max_word)
        self._codes = ((types + 1) * self._radix).sum(1)  # sorted: ``candidates`` made them by np.unique
        self._by_arcs: dict[int, dict[bytes, int]] = {}
        self._types_of: dict[int, set] = {}  # each utterance's word types, as of ``sites``
        self.proposed = self.accepted = 0

    def sites(self, u: int, words: Sequence[int]) -> int:
        """|Sigma| of one utterance's words (candidate indices); call it whenever they change."""
        self._types_of[u] = set(self.cands[u].wtype[list(words)].tolist())
        return self._sites(u, words)

    def step(self, rng, model: WordModel, current: list[list[int]], sigma: np.ndarray) -> bool:
        """One proposal, accepted or not by MH; ``current`` (each utterance's words) and
        ``sigma`` (each one's ``sites``) are updated in place when it is accepted."""
        total = int(sigma.sum())
        if total == 0:
            return False
        self.proposed += 1
        u = min(int(np.searchsorted(np.cumsum(sigma), rng.random() * total, side="right")), sigma.size - 1)
        proposal = self.propose(current, sigma, u, int(rng.integers(sigma[u])))
        if proposal is None:
            return False
        new, log_hastings = proposal
        affected = sorted(new)
        model.begin()
        log_old = sum(model.remove(rng, self._wtypes(v, current[v]), score=True) for v in reversed(affected))
        log_new = sum(model.add(rng, self._wtypes(v, new[v]), score=True) for v in affected)
        if math.log(rng.random()) < log_new - log_old + log_hastings:
            model.commit()
            for v in affected:
                current[v], sigma[v] = new[v], self.sites(v, new[v])
            self.accepted += 1
            return True
        model.undo()
        return False

    def propose(self, current: Sequence[Sequence[int]], sigma: np.ndarray, u: int, r: int):
        """The proposal named by site ``r`` of utterance ``u``: ({utterance: its new words} for
        the utterances it changes, log T(x | x') - log T(x' | x)), or None where it is rejected
        outright (no such types, not an involution, a piece not a word of its lattice)."""
        named = self._name(u, current[u], r)
        if named is None:
            return None
        new, m_old, m_new, total_new = {}, 0, 0, int(sigma.sum())
        w, a, c = named
        for v, words in enumerate(current):
            seen = self._types_of.get(v, ())
            if w not in seen and (a not in seen or c not in seen):
                continue
            m = self._count(v, words, *named)
            if m == 0:
                continue
            swapped = self._swap(v, words, *named)
            if swapped is None or self._swap(v, swapped, *named) != list(words):
                return None
            new[v] = swapped
            m_old, m_new = m_old + m, m_new + self._count(v, swapped, *named)
            total_new += self._sites(v, swapped) - int(sigma[v])
        return new, math.log(m_new * int(sigma.sum()) / (m_old * total_new))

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
        code, out = int(self._codes[w]), []
        while code:
            code, s = divmod(code, S + 2)
            out.append(s - 1)
        return np.array(out, np.int64)

    def _id(self, syl: np.ndarray) -> int:
        """Type id of a syllable sequence, -1 when no lattice has it."""
        if syl.size == 0 or syl.size > self.max_word:
            return -1
        code = int(((syl + 1) * self._radix[:syl.size]).sum())
        k = int(np.searchsorted(self._codes, code))
        return k if k < self._codes.size and self._codes[k] == code else -1

    def _count(self, u: int, words, w: int, a: int, c: int) -> int:
        """m: the sites of ``words`` that name (w, a, c)."""
        t = self.cands[u].wtype[list(words)]
        return int((t == w).sum() + ((t[:-1] == a) & (t[1:] == c)).sum())

    def _swap(self, u: int, words, w: int, a: int, c: int):
        """f: every ``w`` split into ``a c``, every pair ``a c`` merged into ``w``, left to right,
        along the same arcs; None when a piece is not a candidate word of the utterance."""
        cand = self.cands[u]
        t = cand.wtype[list(words)].tolist()
        out, i = [], 0
        while i < len(words):
            k = words[i]
            if t[i] == w:
                arcs = cand.arcs[k][:self.length[w]]
                pieces = (self._word(u, arcs[:self.length[a]]), self._word(u, arcs[self.length[a]:]))
                if None in pieces:
                    return None
                out += pieces
                i += 1
            elif i + 1 < len(words) and t[i] == a and t[i + 1] == c:
                arcs = np.concatenate([cand.arcs[k][:self.length[a]], cand.arcs[words[i + 1]][:self.length[c]]])
                merged = self._word(u, arcs)
                if merged is None:
                    return None
                out.append(merged)
                i += 2
            else:
                out.append(k)
                i += 1
        return out

    def _word(self, u: int, arcs: np.ndarray):
        """The candidate word of utterance ``u`` along exactly these arcs, or None."""
        table = self._by_arcs.get(u)
        if table is None:
            a = self.cands[u].arcs
            real = np.flatnonzero(a[:, 0] >= 0)
            table = self._by_arcs[u] = {a[k][a[k] >= 0].tobytes(): int(k) for k in real}
        return table.get(np.ascontiguousarray(arcs, np.int64).tobytes())
