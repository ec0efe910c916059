"""The word language model of latticelm / NPYLM: a hierarchical Pitman-Yor word n-gram whose base
measure is a hierarchical Pitman-Yor syllable n-gram spelling model (Mochihashi et al. 2009,
Neubig et al. 2012; latticelm's defaults are a word trigram over a syllable trigram).

p_m(w | h)  = (c_hw - d_m t_hw + (theta_m + d_m T_h) p_{m-1}(w | h')) / (theta_m + C_h)
              (h: the last m words, BOS-padded; h': h without its oldest word; one discount and
              strength per level m, Teh 2006), p_0(w) = p0(w);
p0(w)       = (1 - EOS_BASE) prod_k p(s_k | s_{k-c+1} … s_{k-1}) p(EOW | …), BOW-padded;
p0(EOS)     = EOS_BASE.
The syllable n-gram backs off the same way down to a uniform distribution. A table opened at one
level seats a customer at the next (a trigram table seats w after the shorter context; a unigram
table seats the word's spelling in the syllable model), so new words are cheap once their
syllables are common, and a word that follows many different contexts is cheap after any of them.

Contexts of length >= 2 are numbered as they are first used (there are too many possible ones
for dense storage); a syllable context of length m is the number sum_i s_{k-i} (S+1)^(i-1), so
its parent, one syllable shorter, is that number modulo (S+1)^(m-1).
"""

from __future__ import annotations

import math

import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.pitman_yor import Restaurants
from spcoa_jax.speech.syllables import S

EOW = S
"""Dish index of end-of-word in the syllable model; as a context the same index means BOW."""
EOS_BASE = 0.1
"""Base-measure mass of the end of an utterance (a word of its own in the n-gram)."""
WORD_ORDERS = (2, 3)
"""Word n-gram orders the lattice sampler supports (its forward sum is written for them)."""
CHAR_ORDERS = (1, 2, 3)
"""Spelling-model orders (a syllable 4-gram's dense counts would not fit in memory)."""
LENGTH_PRIOR = (2.0, 1.0)
"""Gamma (shape, rate) prior of the Poisson word-length rate (NPYLM): a weak one, mean 2 syllables."""


def pad_cell(char_order: int) -> int:
    """The spelling-model cell of padding (after a word's last syllable); it scores 0."""
    return (S + 1) ** char_order


def check_orders(word_order: int, char_order: int, poisson: bool = False) -> None:
    """Raise ``SpcoaError`` unless both n-gram orders (and the length model with them) are supported."""
    if poisson and char_order > 2:
        raise SpcoaError(f"the Poisson length correction needs char_order <= 2, not {char_order}: its "
                         "normalizer sums over the spelling model's contexts", key="poisson")
    if word_order not in WORD_ORDERS:
        raise SpcoaError(f"word_order {word_order} is not supported, expected one of {WORD_ORDERS}",
                         key="word_order")
    if char_order not in CHAR_ORDERS:
        raise SpcoaError(f"char_order {char_order} is not supported, expected one of {CHAR_ORDERS}",
                         key="char_order")


def spelling_cells(types: np.ndarray, char_order: int = 2) -> np.ndarray:
    """[W, K] word types (syllable ids, -1 padded) -> [W, K+1] flat (context, dish) cells
    ``context * (S+1) + dish`` of the spelling n-grams of s1 … sK EOW (BOW-padded contexts);
    padding points at ``pad_cell(char_order)``."""
    w, k = types.shape
    length = (types >= 0).sum(1)
    dish = np.concatenate([types, np.full((w, 1), -1)], 1)
    dish = np.where(np.arange(k + 1) == length[:, None], EOW, dish)
    padded = np.concatenate([np.full((w, char_order), S), np.where(types >= 0, types, S)], 1)
    ctx = np.zeros((w, k + 1), np.int64)
    for i in range(1, char_order):  # s_{k-i}, BOW before the word
        ctx += padded[:, char_order - i:char_order - i + k + 1] * (S + 1) ** (i - 1)
    return np.where(dish >= 0, ctx * (S + 1) + dish, pad_cell(char_order)).astype(np.int64)


class WordModel:
    """Word n-gram HPYLM over a fixed table of ``W`` word types; ``W`` is BOS in a context, EOS as a dish.

    ``words[m]`` is the level with contexts of ``m`` words (0: the unigram), ``spell[m]`` the
    spelling level with contexts of ``m`` syllables.
    """

    def __init__(self, types: np.ndarray, word_order: int = 2, char_order: int = 2, poisson: bool = False):
        check_orders(word_order, char_order, poisson)
        self.W = types.shape[0]
        self.word_order, self.char_order = word_order, char_order
        self.pairs = spelling_cells(types, char_order)
        self._spelled: dict[int, tuple[tuple[int, int], ...]] = {}
        self.words = [Restaurants(1, self.W + 1, d=0.5, theta=1.0),
                      Restaurants(self.W + 1, self.W + 1, d=0.5, theta=1.0, dense=False)]
        self.words += [Restaurants(0, self.W + 1, d=0.5, theta=1.0, dense=False) for _ in range(2, word_order)]
        self._context: list[dict[tuple[int, ...], int]] = [{} for _ in range(word_order)]
        self.history = [np.zeros((0, m), np.int64) for m in range(word_order)]  # context id -> its words
        self.spell = [Restaurants((S + 1) ** m, S + 1, d=0.5, theta=1.0) for m in range(char_order)]
        self._uniform = 1.0 / (S + 1)
        self._version = 0  # bumped whenever the spelling model (hence p0) changes
        self._known = (-1, np.zeros(1, np.int64), np.zeros(1))  # (version, sorted types, their log p0)
        self.poisson = poisson
        self.length = (types >= 0).sum(1)
        self.rate = LENGTH_PRIOR[0] / LENGTH_PRIOR[1]  # Poisson word-length rate
        self._correction = (-1, np.zeros(types.shape[1] + 1))  # (version, log Po(k) / p(k | spelling))

    # --- contexts -------------------------------------------------------------------------

    def context(self, hist: tuple[int, ...], create: bool = False) -> int | None:
        """Id at level ``len(hist)`` of the context ``hist`` (oldest word first); None if unseen."""
        m = len(hist)
        if m <= 1:
            return hist[0] if m else 0
        ids = self._context[m]
        h = ids.get(hist)
        if h is None and create:
            h = ids[hist] = len(ids)
            if h >= self.history[m].shape[0]:
                self.history[m] = np.concatenate([self.history[m], np.zeros((max(h, 64), m), np.int64)])
            self.history[m][h] = hist
        return h

    def _padded(self, words) -> list[int]:
        return [self.W] * (self.word_order - 1) + list(words) + [self.W]

    # --- spelling model -------------------------------------------------------------------

    def log_cells(self, h: np.ndarray, s: np.ndarray) -> np.ndarray:
        """[Z + 1] log p(s | h) of spelling-model cells (top-level context ``h``, syllable ``s``),
        then a 0 for the padding cell."""
        p = np.full(h.size, self._uniform)
        for m, r in enumerate(self.spell):
            ctx = h % (S + 1) ** m
            p = (r.c[ctx, s] - r.d * r.t[ctx, s] + (r.theta + r.d * r.t_total[ctx]) * p) / (r.theta + r.c_total[ctx])
        out = np.zeros(h.size + 1)
        np.log(p, out=out[:-1])
        return out

    def length_correction(self) -> np.ndarray:
        """[K + 1] log Po(k; rate) - log p(length k | spelling model), k = 0..K, the NPYLM correction
        that gives new words a Poisson length (Mochihashi et al. 2009, eq. 15); zeros without it."""
        version, out = self._correction
        if not self.poisson or version == self._version:
            return out
        p = np.full(S + 1, self._uniform)
        for r in self.spell[:1]:
            p = (r.c[0] - r.d * r.t[0] + (r.theta + r.d * r.t_total[0]) * p) / (r.theta + r.c_total[0])
        T = np.broadcast_to(p, (S + 1, S + 1))  # T[h, s] = p(s | h), h = S: BOW, s = S: EOW
        if self.char_order == 2:
            r = self.spell[1]
            T = (r.c - r.d * r.t + (r.theta + r.d * r.t_total[:, None]) * p) / (r.theta + r.c_total[:, None])
        f = T[S, :S]  # mass of each first syllable
        k = np.arange(out.size)
        log_po = k * math.log(self.rate) - self.rate - np.array([math.lgamma(x + 1) for x in k])
        out = np.zeros(out.size)
        for n in range(1, out.size):
            out[n] = log_po[n] - math.log(float(f @ T[:S, S]))
            f = f @ T[:S, :S]
        self._correction = (self._version, out)
        return out

    def _cell_chain(self, h: int, s: int) -> list[float]:
        """p of syllable ``s`` at every spelling level (uniform first), top context ``h``."""
        p = self._uniform
        out = [p]
        for m, r in enumerate(self.spell):
            ctx = h % (S + 1) ** m
            p = ((int(r.c[ctx, s]) - r.d * int(r.t[ctx, s]) + (r.theta + r.d * int(r.t_total[ctx])) * p)
                 / (r.theta + int(r.c_total[ctx])))
            out.append(p)
        return out

    def _spelling(self, w: int) -> tuple[tuple[int, int], ...]:
        """The (top context, syllable) cells of word type ``w``'s spelling (cached)."""
        cells = self._spelled.get(w)
        if cells is None:
            pad = pad_cell(self.char_order)
            cells = self._spelled[w] = tuple(divmod(int(c), S + 1) for c in self.pairs[w] if c < pad)
        return cells

    def _spell(self, rng, w: int) -> None:
        self._version += 1
        for h, s in self._spelling(w):
            base = self._cell_chain(h, s)
            for m in range(self.char_order - 1, -1, -1):
                if not self.spell[m].add(rng, h % (S + 1) ** m, s, base[m]):
                    break

    def _unspell(self, rng, w: int) -> None:
        self._version += 1
        for h, s in self._spelling(w):
            for m in range(self.char_order - 1, -1, -1):
                if not self.spell[m].remove(rng, h % (S + 1) ** m, s):
                    break

    # --- word model -----------------------------------------------------------------------

    def unigram_prob(self, w: np.ndarray, log_p0: np.ndarray) -> np.ndarray:
        """p1(w) of sorted word types ``w`` (EOS allowed) whose base-measure log-probabilities are
        ``log_p0``; they are remembered until the spelling model changes, for ``add``."""
        self._known = (self._version, w, log_p0)
        return self.words[0].predictive(0, w, np.exp(log_p0))

    def log_p0(self, w: int) -> float:
        """log p0(w) at the current seating (scalar; EOS included)."""
        if w == self.W:
            return math.log(EOS_BASE)
        version, types, known = self._known
        if version == self._version:
            k = int(np.searchsorted(types, w))
            if k < types.size and types[k] == w:
                return float(known[k])
        return (math.log(1.0 - EOS_BASE) + sum(math.log(self._cell_chain(h, s)[-1]) for h, s in self._spelling(w))
                + float(self.length_correction()[self.length[w]]))

    def _contexts(self, padded: list[int], i: int, create: bool = False) -> list[int | None]:
        """The context id of the words before ``padded[i]`` at every level, 0 (the unigram) first."""
        ctxs = [0, padded[i - 1]]
        for m in range(2, self.word_order):
            ctxs.append(self.context(tuple(padded[i - m:i]), create))
        return ctxs

    def _chain(self, ctxs: list[int | None], w: int) -> list[float]:
        """p of word ``w`` at every level (p0 first) in the contexts ``ctxs``."""
        p = math.exp(self.log_p0(w))
        out = [p]
        for r, h in zip(self.words, ctxs):
            if h is not None:
                p = r.predictive1(h, w, p)
            out.append(p)
        return out

    def log_prob(self, hist: tuple[int, ...], w: int) -> float:
        """log p(w | hist) (scalar, for tests and checks); ``hist``: the previous word_order - 1
        words, BOS (= W) padded."""
        return math.log(self._chain(self._contexts(list(hist), len(hist)), w)[-1])

    def add(self, rng, words) -> None:
        """Seat an utterance: every word and EOS after its BOS-padded history."""
        padded = self._padded(words)
        n = self.word_order
        for i in range(n - 1, len(padded)):
            w = padded[i]
            ctxs = self._contexts(padded, i, create=True)
            base = self._chain(ctxs[:-1], w)  # each level's parent; the top level's own p is not needed
            for m in range(n - 1, -1, -1):
                if not self.words[m].add(rng, ctxs[m], w, base[m]):
                    break
                if m == 0 and w != self.W:
                    self._spell(rng, w)

    def remove(self, rng, words) -> None:
        """Unseat an utterance seated by ``add``."""
        padded = self._padded(words)
        n = self.word_order
        for i in range(n - 1, len(padded)):
            w = padded[i]
            ctxs = self._contexts(padded, i)
            for m in range(n - 1, -1, -1):
                if not self.words[m].remove(rng, ctxs[m], w):
                    break
                if m == 0 and w != self.W:
                    self._unspell(rng, w)

    def resample(self, rng) -> None:
        """Resample every level's discount and strength."""
        self._version += 1
        for r in (*self.words, *self.spell):
            r.resample(rng)
        if self.poisson:  # Gamma posterior of the rate given the lengths of the words drawn from p0
            tables = self.words[0].t[0, :self.W]
            self.rate = float(rng.gamma(LENGTH_PRIOR[0] + tables @ self.length,
                                        1.0 / (LENGTH_PRIOR[1] + tables.sum())))

    def check(self) -> None:
        """Raise AssertionError unless every level is consistent and a table at one level is a
        customer at the next, and only then (for tests)."""
        for r in (*self.words, *self.spell):
            r.check()
        for m in range(1, self.word_order):
            parent: dict[tuple[int, int], int] = {}
            for h, dishes in self.words[m].tables.items():
                hist = tuple(self.history[m][h]) if m >= 2 else (h,)
                ph = self.context(hist[1:]) if m >= 2 else 0
                for w, sizes in dishes.items():
                    parent[ph, w] = parent.get((ph, w), 0) + len(sizes)
            assert parent == {(h, w): sum(sizes) for h, dishes in self.words[m - 1].tables.items()
                              for w, sizes in dishes.items()}, m
        spelled: dict[tuple[int, int], int] = {}
        for w, sizes in self.words[0].tables.get(0, {}).items():
            if w != self.W:
                for h, s in self._spelling(w):
                    spelled[h, s] = spelled.get((h, s), 0) + len(sizes)
        for m in range(self.char_order - 1, -1, -1):
            assert spelled == {(h, s): sum(sizes) for h, dishes in self.spell[m].tables.items()
                               for s, sizes in dishes.items()}, ("spell", m)
            below: dict[tuple[int, int], int] = {}
            for h, dishes in self.spell[m].tables.items():
                for s, sizes in dishes.items():
                    key = (h % (S + 1) ** (m - 1) if m else 0, s)
                    below[key] = below.get(key, 0) + len(sizes)
            spelled = below
