"""Syllable lattices: a DAG of syllable arcs with log-scores, one form on the host, one batched.

A ``Lattice`` has one syllable per arc, start node 0 and nodes in topological order
(``src < dst``); ``final`` holds each node's log final weight (-inf where not final), and
``joined`` marks the nodes inside an arc of several syllables, where no word may begin or end
(the recognizer's dictionary held that unit whole: ``こちら``, ``けいじょ``).
Readers build it with ``from_arcs``, which accepts what recognizers write (arcs of several
syllables, marker arcs that carry none) and checks what they must not (cycles, missing states,
NaN weights). ``LatticeBatch`` is the padded array form for batched JAX code.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from spcoa_jax.errors import SpcoaError


class Lattice(NamedTuple):
    """One utterance's recognition lattice (host numpy arrays)."""
    src: np.ndarray     # [A] int32 source node
    dst: np.ndarray     # [A] int32 destination node (> src)
    label: np.ndarray   # [A] int32 syllable id
    score: np.ndarray   # [A] float32 log-score (higher is better)
    final: np.ndarray   # [N] float32 log final weight, -inf where not final
    joined: np.ndarray | None = None  # [N] bool: inside a multi-syllable arc (None: no such node)

    @property
    def n_nodes(self) -> int:
        return int(self.final.shape[0])


class LatticeBatch(NamedTuple):
    """Lattices padded to [U, A] arcs and [U, N] nodes; padded arcs have score -inf."""
    src: np.ndarray
    dst: np.ndarray
    label: np.ndarray
    score: np.ndarray
    final: np.ndarray


class Arc(NamedTuple):
    """An arc as a file states it: ``labels`` may hold several syllables or none (a marker)."""
    src: int
    dst: int
    labels: tuple[int, ...]
    score: float
    line: int | None = None


def chain(syllables: Sequence[int], score: float = 0.0) -> Lattice:
    """The lattice of one string (a 1-best result): a single path."""
    n = len(syllables)
    final = np.full(n + 1, -np.inf, np.float32)
    final[n] = 0.0
    return Lattice(np.arange(n, dtype=np.int32), np.arange(1, n + 1, dtype=np.int32),
                   np.asarray(syllables, np.int32).reshape(n), np.full(n, score, np.float32), final)


def from_arcs(arcs: Sequence[Arc], finals: dict[int, float], start: int, *, path=None,
              allow_empty: bool = False) -> Lattice:
    """Check and normalize a recognizer's lattice into a ``Lattice``.

    Raises ``SpcoaError`` (file and line) on a cycle, a NaN weight, no final state, or, unless
    ``allow_empty``, an utterance with no syllable on any path.
    """
    for a in arcs:
        if not np.isfinite(a.score):
            raise SpcoaError(f"arc weight {a.score} is not a finite number", path=path, line=a.line)
    for n, w in finals.items():
        if np.isnan(w):
            raise SpcoaError(f"final weight of state {n} is NaN", path=path)
    if not finals:
        raise SpcoaError("the lattice has no final state", path=path)
    nodes = {start, *finals} | {a.src for a in arcs} | {a.dst for a in arcs}
    if _topological_order(arcs, nodes) is None:
        raise SpcoaError("the lattice has a cycle (expected a DAG)", path=path, line=_cycle_line(arcs))
    fresh = max(nodes) + 1
    arcs = _expand(arcs, fresh)
    order = _topological_order(arcs, nodes | {a.dst for a in arcs})
    out_arcs, final = _remove_markers(arcs, finals, order)
    lat = _trim(out_arcs, final, start, fresh)
    if lat is None or (lat.src.size == 0 and not allow_empty):
        raise SpcoaError("empty utterance: no path from the start to a final state carries a syllable",
                         path=path)
    return lat


def _topological_order(arcs, nodes) -> list[int] | None:
    """Kahn's order of the nodes, or None when the arcs have a cycle."""
    succ: dict[int, list[int]] = {n: [] for n in nodes}
    indeg = dict.fromkeys(nodes, 0)
    for a in arcs:
        succ[a.src].append(a.dst)
        indeg[a.dst] += 1
    ready = [n for n in nodes if indeg[n] == 0]
    order = []
    while ready:
        n = ready.pop()
        order.append(n)
        for m in succ[n]:
            indeg[m] -= 1
            if indeg[m] == 0:
                ready.append(m)
    return order if len(order) == len(nodes) else None


def _cycle_line(arcs) -> int | None:
    """The line of an arc on a cycle: peel arcs off the acyclic fringe until only cycles remain."""
    remaining = list(arcs)
    while True:
        heads = {a.dst for a in remaining}
        tails = {a.src for a in remaining}
        kept = [a for a in remaining if a.src in heads and a.dst in tails]
        if len(kept) == len(remaining):
            return kept[0].line if kept else None
        remaining = kept


def _expand(arcs, fresh: int) -> list[Arc]:
    """Arcs of several syllables become chains through new nodes (the score on the first)."""
    out = []
    for a in arcs:
        if len(a.labels) <= 1:
            out.append(a)
            continue
        nodes = [a.src, *range(fresh, fresh + len(a.labels) - 1), a.dst]
        fresh += len(a.labels) - 1
        out.extend(Arc(nodes[k], nodes[k + 1], (s,), a.score if k == 0 else 0.0, a.line)
                   for k, s in enumerate(a.labels))
    return out


def _remove_markers(arcs, finals, order):
    """Fold arcs without a syllable (``<s>``, ``<sp>``, ``</s>``) into their successors."""
    out: dict[int, list[tuple[int, int, float]]] = {n: [] for n in order}
    eps: dict[int, list[tuple[int, float]]] = {n: [] for n in order}
    for a in arcs:
        if a.labels:
            out[a.src].append((a.dst, a.labels[0], a.score))
        else:
            eps[a.src].append((a.dst, a.score))
    final = {n: finals.get(n, -np.inf) for n in order}
    for n in reversed(order):
        for v, w in eps[n]:
            out[n].extend((d, s, sc + w) for d, s, sc in out[v])
            final[n] = np.logaddexp(final[n], final[v] + w)
    return out, final


def _trim(out, final, start, fresh) -> Lattice | None:
    """Keep what lies on a path from ``start`` to a final node; renumber in topological order
    (nodes from ``fresh`` on are those ``_expand`` made: ``joined``)."""
    order = []
    seen = set()
    stack = [(start, False)]
    while stack:
        n, done = stack.pop()
        if done:
            order.append(n)
            continue
        if n in seen:
            continue
        seen.add(n)
        stack.append((n, True))
        stack.extend((d, False) for d, _, _ in out[n] if d not in seen)
    order.reverse()  # reverse post-order of a DFS is topological
    alive = {n for n in order if final[n] > -np.inf}
    for n in reversed(order):
        if any(d in alive for d, _, _ in out[n]):
            alive.add(n)
    if start not in alive:
        return None
    keep = [n for n in order if n in alive]
    index = {n: k for k, n in enumerate(keep)}
    rows = [(index[n], index[d], s, sc) for n in keep for d, s, sc in out[n] if d in index]
    rows.sort()
    arr = np.array(rows, np.float64).reshape(-1, 4)
    fin = np.array([final[n] for n in keep], np.float32)
    joined = np.array([n >= fresh for n in keep], bool)
    return Lattice(arr[:, 0].astype(np.int32), arr[:, 1].astype(np.int32), arr[:, 2].astype(np.int32),
                   arr[:, 3].astype(np.float32), fin, joined if joined.any() else None)


def best_path(lat: Lattice) -> list[int]:
    """The highest-scoring path's syllables (Viterbi)."""
    n = lat.n_nodes
    best = np.full(n, -np.inf)
    best[0] = 0.0
    back = np.full(n, -1)
    for k in np.argsort(lat.src, kind="stable"):
        v = best[lat.src[k]] + lat.score[k]
        if v > best[lat.dst[k]]:
            best[lat.dst[k]], back[lat.dst[k]] = v, k
    node = int(np.argmax(best + lat.final))
    out = []
    while node != 0:
        k = back[node]
        out.append(int(lat.label[k]))
        node = int(lat.src[k])
    return out[::-1]


def oracle_errors(lat: Lattice, reference: Sequence[int]) -> int:
    """Fewest syllable edits between any path of the lattice and ``reference`` (the oracle path)."""
    ref = np.asarray(reference)
    j = np.arange(len(ref) + 1)
    d = np.full((lat.n_nodes, len(ref) + 1), np.iinfo(np.int64).max // 2)
    d[0] = j
    for k in np.argsort(lat.src, kind="stable"):
        prev = d[lat.src[k]]
        t = np.concatenate([[prev[0] + 1], np.minimum(prev[1:] + 1, prev[:-1] + (ref != lat.label[k]))])
        d[lat.dst[k]] = np.minimum(d[lat.dst[k]], np.minimum.accumulate(t - j) + j)
    return int(d[np.isfinite(lat.final), -1].min())


def stack(lattices: Sequence[Lattice]) -> LatticeBatch:
    """Pad lattices into one ``LatticeBatch``."""
    a = max(1, max(l.src.size for l in lattices))
    n = max(l.n_nodes for l in lattices)
    u = len(lattices)
    src = np.zeros((u, a), np.int32)
    dst = np.zeros((u, a), np.int32)
    label = np.zeros((u, a), np.int32)
    score = np.full((u, a), -np.inf, np.float32)
    final = np.full((u, n), -np.inf, np.float32)
    for k, l in enumerate(lattices):
        m = l.src.size
        src[k, :m], dst[k, :m], label[k, :m], score[k, :m] = l.src, l.dst, l.label, l.score
        final[k, :l.n_nodes] = l.final
    return LatticeBatch(src, dst, label, score, final)


def unstack(batch: LatticeBatch) -> list[Lattice]:
    """The host lattices of a batch, each trimmed to what lies on a start-to-final path."""
    out = []
    for k in range(batch.src.shape[0]):
        score = np.asarray(batch.score[k])
        ok = np.isfinite(score)
        arcs = [Arc(int(s), int(d), (int(l),), float(w)) for s, d, l, w in
                zip(np.asarray(batch.src[k])[ok], np.asarray(batch.dst[k])[ok],
                    np.asarray(batch.label[k])[ok], score[ok])]
        fin = np.asarray(batch.final[k])
        finals = {int(n): float(fin[n]) for n in np.flatnonzero(np.isfinite(fin))}
        out.append(from_arcs(arcs, finals, 0, allow_empty=True))
    return out
