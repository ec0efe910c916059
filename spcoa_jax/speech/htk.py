"""HTK Standard Lattice Format (SLF): ``N= L=`` header, ``I= [W=]`` nodes, ``J= S= E= [W=] a= [l=]`` links.

Labels sit on links (``W=``) or on their end node (``W=`` of ``I=``); ``a=`` (acoustic) and
``l=`` (language) are log-likelihoods, summed into the arc score. ``!NULL`` and the markers carry
no syllable. Start and end nodes are the ones ``start=`` / ``end=`` name, else the node without
incoming / outgoing links.
"""

from __future__ import annotations

import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.lattice import Arc, Lattice, from_arcs
from spcoa_jax.speech.syllables import KANA, MARKERS, kana_to_syllables
from spcoa_jax.speech.textio import read_lines, write_text_atomic

_SILENT = {*MARKERS, "!NULL", "<eps>"}


def _fields(raw, path, line):
    out = {}
    for tok in raw.split():
        if "=" not in tok:
            raise SpcoaError(f"expected 'key=value', got {tok!r}", path=path, line=line)
        k, v = tok.split("=", 1)
        out[k] = v
    return out


def _number(fields, key, path, line, default=None):
    if key not in fields:
        if default is None:
            raise SpcoaError(f"missing {key}=", path=path, line=line)
        return default
    try:
        v = float(fields[key])
    except ValueError:
        raise SpcoaError(f"{key}={fields[key]!r} is not a number", path=path, line=line) from None
    if np.isnan(v):
        raise SpcoaError(f"{key}= is NaN", path=path, line=line)
    return v


def _word(w, path, line):
    return () if w in _SILENT else tuple(kana_to_syllables(w, path=path, line=line))


def read_slf(path, *, encoding: str | None = None, allow_empty: bool = False) -> Lattice:
    """One HTK SLF lattice."""
    n_nodes = None
    node_word: dict[int, tuple[int, ...]] = {}
    links, header = [], {}
    for n, raw in enumerate(read_lines(path, encoding), 1):
        raw = raw.strip()
        if not raw or raw.startswith("#"):
            continue
        f = _fields(raw, path, n)
        if "N" in f:
            n_nodes = int(_number(f, "N", path, n))
        elif "I" in f:
            node = int(_number(f, "I", path, n))
            node_word[node] = _word(f["W"], path, n) if "W" in f else ()
        elif "J" in f:
            links.append((f, n))
        else:
            header.update(f)
    if n_nodes is None:
        raise SpcoaError("missing the 'N= L=' size line", path=path)
    arcs = []
    for f, n in links:
        s, e = int(_number(f, "S", path, n)), int(_number(f, "E", path, n))
        for node in (s, e):
            if not 0 <= node < n_nodes:
                raise SpcoaError(f"link to node {node}, outside 0..{n_nodes - 1}", path=path, line=n)
        labels = _word(f["W"], path, n) if "W" in f else node_word.get(e, ())
        score = _number(f, "a", path, n, 0.0) + _number(f, "l", path, n, 0.0)
        arcs.append(Arc(s, e, labels, score, n))
    starts = {a.src for a in arcs} - {a.dst for a in arcs}
    ends = {a.dst for a in arcs} - {a.src for a in arcs}
    start = int(header["start"]) if "start" in header else min(starts, default=0)
    end = int(header["end"]) if "end" in header else max(ends, default=start)
    return from_arcs(arcs, {end: 0.0}, start, path=path, allow_empty=allow_empty)


def write_slf(path, lattice: Lattice, *, encoding: str = "utf-8") -> None:
    """Write a lattice as SLF; final weights become links into one added end node."""
    finals = np.flatnonzero(np.isfinite(lattice.final))
    end = lattice.n_nodes
    lines = ["VERSION=1.0", f"start=0 end={end}", f"N={end + 1} L={lattice.src.size + finals.size}"]
    lines += [f"I={k}" for k in range(end + 1)]
    links = [(s, d, f"W={KANA[l]} ", w) for s, d, l, w in
             zip(lattice.src, lattice.dst, lattice.label, lattice.score)]
    links += [(n, end, "W=!NULL ", lattice.final[n]) for n in finals]
    lines += [f"J={k} S={s} E={d} {w}a={a:.6g}" for k, (s, d, w, a) in enumerate(links)]
    write_text_atomic(path, "\n".join(lines) + "\n", encoding)
