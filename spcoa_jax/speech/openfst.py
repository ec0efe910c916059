"""OpenFST text lattices, as the paper's Julius -> latticelm pipeline writes them.

One file per utterance: ``src dst isym osym [weight]`` arc lines and ``state [weight]`` final
lines; labels are symbol names (or ids) of a table ``isyms.txt`` (``<eps> 0``, ``<phi> 1``, …).
A label is one syllable or several (a recognizer with a word dictionary); ``<s>``, ``<sp>``,
``</s>``, ``<eps>`` carry none. Weights are costs, -log p (``weights="cost"``, OpenFST's
tropical convention and how latticelm reads the authors' Julius lattices: read so, their Viterbi
path errs on 30 % of the dev folder's syllables, read as log-likelihoods (``"loglik"``) on 37 %).
The binary format is read by
:mod:`~spcoa_jax.speech.openfst_binary`, a folder of lattices by
:mod:`~spcoa_jax.speech.lattice_folder`.
"""

from __future__ import annotations

import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.lattice import Arc, Lattice, from_arcs
from spcoa_jax.speech.syllables import KANA, MARKERS, kana_to_syllables
from spcoa_jax.speech.textio import read_lines, write_text_atomic

SYMBOLS_FILE = "isyms.txt"
_SILENT = {*MARKERS, "<eps>", "<phi>"}
SIGN = {"loglik": 1.0, "cost": -1.0}
"""Score = sign * weight: an FST's weights are costs; ``loglik`` reads them as log-likelihoods."""


def label_syllables(name: str, path=None, line: int | None = None) -> tuple[int, ...]:
    """The syllables a symbol stands for: none for ``<eps>``, ``<phi>`` and the markers."""
    return () if name in _SILENT else tuple(kana_to_syllables(name, path=path, line=line))


def read_symbols(path, encoding: str | None = None) -> dict[str, tuple[int, ...]]:
    """A symbol table -> {name or id as text: syllables}; both spellings of a label resolve."""
    table: dict[str, tuple[int, ...]] = {}
    for n, raw in enumerate(read_lines(path, encoding), 1):
        parts = raw.split()
        if not parts:
            continue
        if len(parts) != 2 or not parts[1].isdigit():
            raise SpcoaError(f"expected 'symbol id', got {raw!r}", path=path, line=n)
        table[parts[0]] = table[parts[1]] = label_syllables(parts[0], path, n)
    return table


def _label(token, symbols, path, line):
    if symbols is None:
        return label_syllables(token, path, line)
    if token not in symbols:
        raise SpcoaError(f"symbol {token!r} is not in the symbol table", path=path, line=line)
    return symbols[token]


def _weight(token, sign, path, line):
    try:
        w = float(token)
    except ValueError:
        raise SpcoaError(f"weight {token!r} is not a number", path=path, line=line) from None
    if np.isnan(w):
        raise SpcoaError("weight is NaN", path=path, line=line)
    return sign * w


def read_openfst(path, symbols: dict | None = None, *, encoding: str | None = None,
                 weights: str = "cost", allow_empty: bool = False) -> Lattice:
    """One OpenFST text lattice. ``symbols`` from ``read_symbols`` (None: labels are kana)."""
    sign = SIGN[weights]
    arcs, finals = [], {}
    start = None
    for n, raw in enumerate(read_lines(path, encoding), 1):
        f = raw.split()
        if not f:
            continue
        if len(f) in (1, 2):
            state = _state(f[0], path, n)
            finals[state] = _weight(f[1], sign, path, n) if len(f) == 2 else 0.0
        elif len(f) in (4, 5):
            src, dst = _state(f[0], path, n), _state(f[1], path, n)
            start = src if start is None else start
            labels = _label(f[2], symbols, path, n)
            arcs.append(Arc(src, dst, labels, _weight(f[4], sign, path, n) if len(f) == 5 else 0.0, n))
        else:
            raise SpcoaError(f"expected 'src dst isym osym [weight]' or 'state [weight]', got {raw!r}",
                             path=path, line=n)
    if start is None:
        raise SpcoaError("no arc: empty utterance", path=path)
    _check_states(arcs, finals, path)
    return from_arcs(arcs, finals, start, path=path, allow_empty=allow_empty)


def _state(token, path, line) -> int:
    if not token.isdigit():
        raise SpcoaError(f"state {token!r} is not a non-negative integer", path=path, line=line)
    return int(token)


def _check_states(arcs, finals, path):
    """An arc must lead to a state that exists: one with arcs of its own, or a final one."""
    defined = {a.src for a in arcs} | set(finals)
    for a in arcs:
        if a.dst not in defined:
            raise SpcoaError(f"arc to state {a.dst}, which has no arcs and is not final",
                             path=path, line=a.line)


def write_openfst(path, lattice: Lattice, *, weights: str = "cost", encoding: str = "utf-8") -> None:
    """Write a lattice as OpenFST text with kana labels (input and output label alike), one
    syllable an arc: ``joined`` (where words may not break) is not written."""
    sign = SIGN[weights]
    lines = [f"{s} {d} {KANA[l]} {KANA[l]} {sign * w:.6g}"
             for s, d, l, w in zip(lattice.src, lattice.dst, lattice.label, lattice.score)]
    lines += [f"{n} {sign * w:.6g}" for n, w in enumerate(lattice.final) if np.isfinite(w)]
    write_text_atomic(path, "\n".join(lines) + "\n", encoding)


def write_symbols(path, encoding: str = "utf-8") -> None:
    """The symbol table of the syllable inventory, ``<eps> 0`` and ``<phi> 1`` first."""
    names = ["<eps>", "<phi>", *MARKERS, *KANA]
    write_text_atomic(path, "".join(f"{s} {k}\n" for k, s in enumerate(names)), encoding)

