"""The word language model of latticelm / NPYLM: a hierarchical Pitman-Yor word bigram whose base
measure is a hierarchical Pitman-Yor syllable bigram spelling model (Mochihashi et al. 2009,
Neubig et al. 2012).

p(w | v) = (c_vw - d2 t_vw + (theta2 + d2 T_v) p1(w)) / (theta2 + C_v)    (v: previous word or BOS)
p1(w)    = (c_w - d1 t_w + (theta1 + d1 T) p0(w)) / (theta1 + C)
p0(w)    = (1 - EOS_BASE) prod_k p(s_k | s_{k-1}) p(EOW | s_K), s_0 = BOW;  p0(EOS) = EOS_BASE.
The syllable bigram backs off to a syllable unigram and that to uniform. A table opened at one
level seats a customer at the next (a bigram table seats w in the unigram; a unigram table seats
the word's spelling in the syllable model), so new words are cheap once their syllables are
common, and a word that follows many different words is cheap after any of them.
"""

from __future__ import annotations

import math

import numpy as np

from spcoa_jax.speech.ffbs import factors
from spcoa_jax.speech.pitman_yor import Restaurants, undo
from spcoa_jax.speech.syllables import S

EOW = S
"""Dish index of end-of-word in the syllable model; as a context the same index means BOW."""
EOS_BASE = 0.1
"""Base-measure mass of the end of an utterance (a word of its own in the bigram)."""
PAD_CELL = (S + 1) ** 2
"""The spelling-model cell of padding (after a word's last syllable); it scores 0."""


def spelling_pairs(types: np.ndarray) -> np.ndarray:
    """[W, K] word types (syllable ids, -1 padded) -> [W, K+1] flat (context, dish) cells of the
    bigrams BOW s1, s1 s2, …, sK EOW; padding points at cell ``(S+1)**2``, which scores 0."""
    w, k = types.shape
    length = (types >= 0).sum(1)
    prev = np.concatenate([np.full((w, 1), S), np.where(types >= 0, types, S)], 1)
    nxt = np.concatenate([types, np.full((w, 1), -1)], 1)
    nxt = np.where(np.arange(k + 1) == length[:, None], EOW, nxt)
    return np.where(nxt >= 0, prev * (S + 1) + nxt, PAD_CELL).astype(np.int64)


class WordModel:
    """Word bigram HPYLM over a fixed table of ``W`` word types; ``W`` is BOS as a context, EOS as a dish."""

    def __init__(self, types: np.ndarray):
        self.W = types.shape[0]
        self.pairs = spelling_pairs(types)
        self._spelled: dict[int, tuple[tuple[int, int], ...]] = {}
        self.word2 = Restaurants(self.W + 1, self.W + 1, d=0.5, theta=1.0, dense=False)
        self.word1 = Restaurants(1, self.W + 1, d=0.5, theta=1.0)
        self.bigram = Restaurants(S + 1, S + 1, d=0.5, theta=1.0)
        self.unigram = Restaurants(1, S + 1, d=0.5, theta=1.0)
        self._uniform = 1.0 / (S + 1)
        self._version = 0  # bumped whenever the spelling model (hence p0) changes
        self._known = (-1, np.zeros(1, np.int64), np.zeros(1))  # (version, sorted types, their log p0)
        self._memo: tuple[int, dict[int, float]] = (-1, {})  # (version, {type: log p0}) looked up
        self._journal: list = []

    def factors(self, types, cell_h, cell_s, spelling, inverse, eos):
        """p1 [Q+1], lambda of the contexts [Q+1] and of each word [P] of an utterance's sorted
        word types ``types`` (EOS last), spelled by spelling-model cells ``cell_h``/``cell_s``
        (``spelling`` indexes them), its words of type ``inverse``, the EOS pseudo-words the slice
        ``eos`` (``ffbs.factors``). log p0 of the types is remembered until the spelling model
        changes, for ``add``."""
        p1, lam_ctx, lam, log_p0 = factors(
            types, cell_h, cell_s, spelling, inverse, eos.start, eos.stop, self.unigram.state(),
            self.bigram.state(), self.word1.state(), self.word2.state(), self._uniform, EOS_BASE)
        self._known = (self._version, types, log_p0)
        return p1, lam_ctx, lam

    def log_p0(self, w: int) -> float:
        """log p0(w) at the current seating (scalar; EOS included)."""
        if w == self.W:
            return math.log(EOS_BASE)
        if self._memo[0] != self._version:  # the spelling model changed: forget
            self._memo = (self._version, {})
        lp = self._memo[1].get(w)
        if lp is None:
            lp = self._memo[1][w] = self._log_p0(w)
        return lp

    def _log_p0(self, w: int) -> float:
        version, types, known = self._known
        if version == self._version:
            k = int(np.searchsorted(types, w))
            if k < types.size and types[k] == w:
                return float(known[k])
        u, b = self.unigram, self.bigram
        lp = math.log(1.0 - EOS_BASE)
        for h, s in self._spelling(w):
            p1 = ((int(u.c[0, s]) - u.d * int(u.t[0, s]) + (u.theta + u.d * int(u.t_total[0])) * self._uniform)
                  / (u.theta + int(u.c_total[0])))
            lp += math.log((int(b.c[h, s]) - b.d * int(b.t[h, s]) + (b.theta + b.d * int(b.t_total[h])) * p1)
                           / (b.theta + int(b.c_total[h])))
        return lp

    def log_prob(self, v: int, w: int) -> float:
        """log p(w | v) (scalar, for tests and checks)."""
        p1 = self.word1.predictive1(0, w, math.exp(self.log_p0(w)))
        return math.log(self.word2.predictive1(v, w, p1))

    def add(self, rng, words, score: bool = False) -> float:
        """Seat an utterance: the bigrams BOS w1, w1 w2, …, wn EOS. With ``score``, returns the
        sum of their log predictive probabilities, each at the seating just before it (else 0)."""
        log_p = 0.0
        for v, w in zip([self.W, *words], [*words, self.W]):
            p0 = math.exp(self.log_p0(w))
            p1 = self.word1.predictive1(0, w, p0)
            if score:
                log_p += math.log(self.word2.predictive1(v, w, p1))
            if self.word2.add(rng, v, w, p1):
                if self.word1.add(rng, 0, w, p0) and w != self.W:
                    self._spell(rng, w)
        return log_p

    def _spelling(self, w: int) -> tuple[tuple[int, int], ...]:
        """The (context, syllable) bigrams of word type ``w``'s spelling (cached)."""
        cells = self._spelled.get(w)
        if cells is None:
            cells = self._spelled[w] = tuple(divmod(int(c), S + 1) for c in self.pairs[w] if c < PAD_CELL)
        return cells

    def _spell(self, rng, w: int) -> None:
        self._version += 1
        u = self.unigram
        for h, s in self._spelling(w):
            p1 = ((int(u.c[0, s]) - u.d * int(u.t[0, s]) + (u.theta + u.d * int(u.t_total[0])) * self._uniform)
                  / (u.theta + int(u.c_total[0])))
            if self.bigram.add(rng, h, s, p1):
                u.add(rng, 0, s, self._uniform)

    def remove(self, rng, words, score: bool = False) -> float:
        """Unseat an utterance seated by ``add``. With ``score``, last bigram first, and returns
        what ``add`` would have returned for the seating it leaves: the log predictive of each
        bigram at the seating right after its removal; else in ``add``'s order, returning 0."""
        log_p = 0.0
        bigrams = list(zip([self.W, *words], [*words, self.W]))
        for v, w in reversed(bigrams) if score else bigrams:
            if self.word2.remove(rng, v, w) and self.word1.remove(rng, 0, w) and w != self.W:
                self._version += 1
                for h, s in self._spelling(w):
                    if self.bigram.remove(rng, h, s):
                        self.unigram.remove(rng, 0, s)
            if score:
                log_p += self.log_prob(v, w)
        return log_p

    def begin(self) -> None:
        """Record every seating change from now on, for ``undo``."""
        self._journal = []
        for r in self._levels():
            r.journal = self._journal

    def undo(self) -> None:
        """Back to the exact seating at ``begin``; stop recording."""
        undo(self._journal)
        self.commit()
        self._version += 1

    def commit(self) -> None:
        """Keep the changes since ``begin``; stop recording."""
        for r in self._levels():
            r.journal = None

    def _levels(self):
        return (self.word2, self.word1, self.bigram, self.unigram)

    def resample(self, rng) -> None:
        """Resample every level's discount and strength."""
        self._version += 1
        for r in self._levels():
            r.resample(rng)
