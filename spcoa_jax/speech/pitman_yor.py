"""Pitman-Yor restaurants on the host: seating arrangements, predictive probabilities, hyper-parameters.

Why on the host: a blocked Gibbs step removes and re-adds one utterance's few words, and each
add or remove may open or close tables recursively up the hierarchy; the number of tables and
word types grows and shrinks as the sampler runs. That is a handful of tiny, data-dependent
updates per utterance, which numpy does in microseconds, while fixed-capacity JAX state would
recompile or waste memory. What is heavy (the forward sums over a lattice) stays vectorized.

One ``Restaurants`` holds one level of a hierarchy: ``H`` contexts (restaurants) sharing a
discount ``d`` and strength ``theta`` (Teh 2006), over ``D`` dishes. Per-dish counts are dense
[H, D] arrays (for vectorized look-ups) where that is small, and only the seating dictionary
where it is not (a word bigram: one context per word type); there, the served (context, dish)
pairs also sit in flat slot arrays (``served``), so a lattice finds the bigrams it can use with
one look-up.
"""

from __future__ import annotations

import numpy as np


class Restaurants:
    """Customers ``c[h, w]`` and tables ``t[h, w]`` of dish ``w`` in context ``h``, with each table's size."""

    def __init__(self, n_contexts: int, n_dishes: int, d: float = 0.5, theta: float = 1.0,
                 dense: bool = True):
        self.c = np.zeros((n_contexts, n_dishes), np.int64) if dense else None
        self.t = np.zeros((n_contexts, n_dishes), np.int64) if dense else None
        self.c_total = np.zeros(n_contexts, np.int64)
        self.t_total = np.zeros(n_contexts, np.int64)
        self.tables: dict[int, dict[int, list[int]]] = {}  # context -> dish -> table sizes
        self.d, self.theta = float(d), float(theta)
        # every served (context, dish) pair also owns a slot of these arrays, so that the pairs
        # a lattice can use are found by one vectorized look-up, not a walk over the dictionaries
        self._slot: dict[tuple[int, int], int] = {}
        self._free: list[int] = []
        self.slot_h = np.zeros(0, np.int64)
        self.slot_w = np.zeros(0, np.int64)
        self.slot_c = np.zeros(0, np.int64)  # 0 marks a free slot
        self.slot_t = np.zeros(0, np.int64)
        self.journal: list | None = None  # while a list, every seating change is appended (``undo``)

    def predictive1(self, h: int, w: int, base: float) -> float:
        """Scalar p(w | h), read from the seating (any storage)."""
        sizes = self.tables.get(h, {}).get(w, ())
        return ((sum(sizes) - self.d * len(sizes) + (self.theta + self.d * int(self.t_total[h])) * base)
                / (self.theta + int(self.c_total[h])))

    def served(self):
        """Every served pair: contexts [M], dishes [M] and their own part of p(w | h),
        (c - d t) / (theta + C_h) [M]."""
        live = np.flatnonzero(self.slot_c)
        h = self.slot_h[live]
        own = (self.slot_c[live] - self.d * self.slot_t[live]) / (self.theta + self.c_total[h])
        return h, self.slot_w[live], own

    def state(self) -> tuple:
        """The seating as arrays and scalars, for the compiled draw (``ffbs``): dense ``(c, t,
        c_total, t_total, d, theta)``, else ``(slot_h, slot_w, slot_c, slot_t, c_total, t_total,
        d, theta)``."""
        if self.c is not None:
            return self.c, self.t, self.c_total, self.t_total, self.d, self.theta
        return (self.slot_h, self.slot_w, self.slot_c, self.slot_t, self.c_total, self.t_total,
                self.d, self.theta)

    def _slot_of(self, h: int, w: int) -> int:
        slot = self._slot.get((h, w))
        if slot is None:
            if not self._free:
                n = self.slot_h.size
                grow = max(n, 64)
                for name in ("slot_h", "slot_w", "slot_c", "slot_t"):
                    setattr(self, name, np.concatenate([getattr(self, name), np.zeros(grow, np.int64)]))
                self._free = list(range(n + grow - 1, n - 1, -1))
            slot = self._slot[h, w] = self._free.pop()
            self.slot_h[slot], self.slot_w[slot] = h, w
        return slot

    def add(self, rng, h: int, w: int, base_w: float) -> bool:
        """Seat a customer for dish ``w``; True when it opened a table (the parent gets one too)."""
        sizes = self.tables.get(h, {}).get(w, ())
        k = _draw(rng, [n - self.d for n in sizes], (self.theta + self.d * self.t_total[h]) * base_w) if sizes else 0
        return self._seat(h, w, k, k == len(sizes))

    def remove(self, rng, h: int, w: int) -> bool:
        """Unseat a customer of dish ``w`` (a table chosen by size); True when its table closed."""
        sizes = self.tables[h][w]
        return self._unseat(h, w, _draw(rng, sizes, 0.0) if len(sizes) > 1 else 0)

    def _seat(self, h: int, w: int, k: int, new: bool) -> bool:
        """A customer at table ``k`` of dish ``w``, or at a new table inserted at ``k``."""
        sizes = self.tables.setdefault(h, {}).setdefault(w, [])
        slot = self._slot_of(h, w)
        self.slot_c[slot] += 1
        self.c_total[h] += 1
        if self.c is not None:
            self.c[h, w] += 1
        if self.journal is not None:
            self.journal.append((self, True, h, w, k, new))
        if not new:
            sizes[k] += 1
            return False
        sizes.insert(k, 1)
        self.slot_t[slot] += 1
        self.t_total[h] += 1
        if self.t is not None:
            self.t[h, w] += 1
        return True

    def _unseat(self, h: int, w: int, k: int) -> bool:
        dishes = self.tables[h]
        sizes = dishes[w]
        sizes[k] -= 1
        slot = self._slot[h, w]
        self.slot_c[slot] -= 1
        self.c_total[h] -= 1
        if self.c is not None:
            self.c[h, w] -= 1
        closed = not sizes[k]
        if self.journal is not None:
            self.journal.append((self, False, h, w, k, closed))
        if not closed:
            return False
        sizes.pop(k)
        self.slot_t[slot] -= 1
        if not sizes:
            del dishes[w]
            del self._slot[h, w]
            self._free.append(slot)
            if not dishes:
                del self.tables[h]
        self.t_total[h] -= 1
        if self.t is not None:
            self.t[h, w] -= 1
        return True

    def table_sizes(self) -> np.ndarray:
        return np.array([s for dishes in self.tables.values() for v in dishes.values() for s in v], np.int64)

    def resample(self, rng, a_d=1.0, b_d=1.0, shape=1.0, rate=1.0) -> None:
        """Draw ``d`` ~ Beta and ``theta`` ~ Gamma given the seating (Teh 2006, auxiliary variables)."""
        d, theta = self.d, self.theta
        busy = self.t_total > 0
        c, t = self.c_total[busy], self.t_total[busy]
        x = rng.beta(theta + 1.0, np.maximum(c - 1, 1)) if c.size else np.ones(0)
        x = np.where(c >= 2, x, 1.0)
        i = _below(t)
        y = rng.random(i.size) < theta / (theta + d * i)
        j = _below(self.table_sizes())
        z = rng.random(j.size) < (j - 1) / (j - d)
        self.d = float(np.clip(rng.beta(a_d + np.sum(~y), b_d + np.sum(~z)), 1e-3, 0.999))
        self.theta = float(max(rng.gamma(shape + y.sum(), 1.0 / (rate - np.log(x).sum())), 1e-3))

    def customers(self, w: int) -> int:
        """Customers of dish ``w`` over all contexts (for tests)."""
        return sum(sum(dishes.get(w, ())) for dishes in self.tables.values())

    def tables_of(self, w: int) -> int:
        """Tables serving dish ``w`` over all contexts (for tests)."""
        return sum(len(dishes.get(w, ())) for dishes in self.tables.values())

    def check(self) -> None:
        """Raise AssertionError if counts and table sizes disagree (for tests)."""
        c_total = np.zeros_like(self.c_total)
        t_total = np.zeros_like(self.t_total)
        c = None if self.c is None else np.zeros_like(self.c)
        t = None if self.t is None else np.zeros_like(self.t)
        for h, dishes in self.tables.items():
            assert dishes, h
            for w, sizes in dishes.items():
                assert sizes and min(sizes) > 0, (h, w, sizes)
                c_total[h] += sum(sizes)
                t_total[h] += len(sizes)
                if c is not None:
                    c[h, w], t[h, w] = sum(sizes), len(sizes)
        assert (c_total == self.c_total).all() and (t_total == self.t_total).all()
        h, w, own = self.served()
        assert sorted(zip(h.tolist(), w.tolist())) == sorted((h, w) for h, d in self.tables.items() for w in d)
        want = [(sum(self.tables[a][b]) - self.d * len(self.tables[a][b])) / (self.theta + self.c_total[a])
                for a, b in zip(h.tolist(), w.tolist())]
        assert np.allclose(own, want)
        if c is not None:
            assert (c == self.c).all() and (t == self.t).all()


def undo(journal: list) -> None:
    """Revert the seating changes of ``journal`` (restaurants' entries, in order), newest first:
    the exact earlier seating, table order included, comes back."""
    for r, seated, h, w, k, flag in reversed(journal):
        journal_of_r, r.journal = r.journal, None
        if seated:
            r._unseat(h, w, k)
        else:
            r._seat(h, w, k, flag)
        r.journal = journal_of_r
    journal.clear()


def _below(n: np.ndarray) -> np.ndarray:
    """1, …, n_0 - 1, then 1, …, n_1 - 1, …: each count's smaller positive integers, in turn."""
    m = np.maximum(n - 1, 0)
    return (np.arange(m.sum()) - np.repeat(np.cumsum(m) - m, m) + 1).astype(np.float64)


def _draw(rng, weights: list, extra: float) -> int:
    """Index into ``weights`` + [extra], proportionally (plain Python: the lists are short)."""
    r = rng.random() * (sum(weights) + extra)
    for k, w in enumerate(weights):
        r -= w
        if r < 0:
            return k
    return len(weights)
