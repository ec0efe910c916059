"""Binary OpenFST lattices (what ``fstcompile`` writes and latticelm reads): vector FSTs with
standard (tropical) or log arcs.

Layout, little-endian, as OpenFST writes it: a header (int32 magic 2125659606; fst type and arc
type as int32-length strings; int32 version 2; int32 flags; uint64 properties; int64 start,
number of states and number of arcs, the last 0 when not counted), the input and output symbol
tables when flags 1 and 2 say so, then per state its final weight (float32, +inf where not
final), its int64 number of arcs and the arcs (int32 ilabel, int32 olabel, float32 weight,
int32 nextstate). Labels are ids of a symbol table (``isyms.txt``, or the one in the file);
weights are read like the text format's (costs unless ``weights="loglik"``).
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import NamedTuple

import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.lattice import Arc, Lattice, from_arcs
from spcoa_jax.speech.openfst import SIGN, label_syllables
from spcoa_jax.speech.syllables import MARKERS

FST_MAGIC = 2125659606
SYMBOLS_MAGIC = 2125658996
ARC_TYPES = ("standard", "log")
"""Arc types read: both hold float32 weights."""
VERSION = 2
HAS_ISYMBOLS, HAS_OSYMBOLS, IS_ALIGNED = 1, 2, 4  # the header's flags
_ARC = np.dtype([("ilabel", "<i4"), ("olabel", "<i4"), ("weight", "<f4"), ("nextstate", "<i4")])
_EXPANDED_MUTABLE = 3
"""The property bits written: expanded, mutable (what a VectorFst always is)."""


class FstHeader(NamedTuple):
    fst_type: str
    arc_type: str
    version: int
    flags: int
    properties: int
    start: int
    num_states: int
    num_arcs: int


class BinaryFst(NamedTuple):
    """A binary vector FST as stored: states 0..S-1, their arcs in file order."""

    header: FstHeader
    final: np.ndarray               # float32 [S] final weight, +inf where not final
    src: np.ndarray                 # int32 [A] the state each arc leaves
    arcs: np.ndarray                # [A] records (ilabel, olabel, weight, nextstate)
    isymbols: dict[int, str] | None  # the input symbol table stored in the file, if any


class _Cursor:
    """Reads little-endian fields off a byte string, naming what was cut short."""

    def __init__(self, data: bytes, path):
        self.data, self.pos, self.path = data, 0, path

    def take(self, n: int, what: str) -> bytes:
        if self.pos + n > len(self.data):
            raise SpcoaError(f"truncated OpenFST binary: {what} ({n} bytes from byte "
                             f"{self.pos}) runs past its end ({len(self.data)} bytes)",
                             path=self.path)
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def unpack(self, fmt: str, what: str):
        return struct.unpack("<" + fmt, self.take(struct.calcsize("<" + fmt), what))[0]

    def string(self, what: str) -> str:
        n = self.unpack("i", what)
        if not 0 <= n <= 1 << 20:
            raise SpcoaError(f"bad OpenFST binary: {what} has length {n}", path=self.path)
        return self.take(n, what).decode("utf-8", errors="replace")


def _header(c: _Cursor) -> FstHeader:
    magic = c.unpack("i", "the magic number")
    if magic != FST_MAGIC:
        raise SpcoaError(f"not an OpenFST binary: magic {magic}, expected {FST_MAGIC}",
                         path=c.path)
    h = FstHeader(c.string("the fst type"), c.string("the arc type"), c.unpack("i", "version"),
                  c.unpack("i", "flags"), c.unpack("Q", "properties"), c.unpack("q", "start"),
                  c.unpack("q", "the number of states"), c.unpack("q", "the number of arcs"))
    if h.fst_type != "vector":
        raise SpcoaError(f"fst type {h.fst_type!r}, expected 'vector' (convert with "
                         f"fstconvert --fst_type=vector)", path=c.path)
    if h.arc_type not in ARC_TYPES:
        raise SpcoaError(f"arc type {h.arc_type!r}, expected one of {', '.join(ARC_TYPES)}",
                         path=c.path)
    if h.version != VERSION:
        raise SpcoaError(f"vector FST version {h.version}, expected {VERSION}", path=c.path)
    return h


def _symbol_table(c: _Cursor) -> dict[int, str]:
    magic = c.unpack("i", "the symbol table's magic number")
    if magic != SYMBOLS_MAGIC:
        raise SpcoaError(f"bad symbol table in the OpenFST binary: magic {magic}, expected "
                         f"{SYMBOLS_MAGIC}", path=c.path)
    c.string("the symbol table's name")
    c.unpack("q", "the symbol table's available key")
    size = c.unpack("q", "the symbol table's size")
    table = {}
    for _ in range(size):
        name = c.string("a symbol")
        table[c.unpack("q", "a symbol's key")] = name
    return table


def read_fst_file(path) -> BinaryFst:
    """The states, arcs and symbol table of a binary vector FST, as stored."""
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        raise SpcoaError(f"cannot read the OpenFST binary ({err.strerror})", path=path) from None
    c = _Cursor(data, path)
    h = _header(c)
    if h.flags & IS_ALIGNED:
        raise SpcoaError("an aligned OpenFST binary (written with --fst_align): expected an "
                         "unaligned one, as fstcompile writes by default", path=path)
    isymbols = _symbol_table(c) if h.flags & HAS_ISYMBOLS else None
    if h.flags & HAS_OSYMBOLS:
        _symbol_table(c)
    final, src, arcs = [], [], []
    while (h.num_states < 0 and c.pos < len(data)) or len(final) < h.num_states:
        s = len(final)
        final.append(c.unpack("f", f"the final weight of state {s}"))
        n = c.unpack("q", f"the arc count of state {s}")
        if n < 0:
            raise SpcoaError(f"state {s} has {n} arcs", path=path)
        arcs.append(np.frombuffer(c.take(n * _ARC.itemsize, f"the {n} arcs of state {s}"), _ARC))
        src.append(np.full(n, s, np.int32))
    if c.pos != len(data):
        raise SpcoaError(f"{len(data) - c.pos} bytes after the last of the {len(final)} states",
                         path=path)
    arcs = np.concatenate(arcs) if arcs else np.zeros(0, _ARC)
    bad = np.flatnonzero((arcs["nextstate"] < 0) | (arcs["nextstate"] >= len(final)))
    if bad.size:
        raise SpcoaError(f"an arc of state {np.concatenate(src)[bad[0]]} leads to state "
                         f"{arcs['nextstate'][bad[0]]}, not one of the {len(final)}", path=path)
    if not 0 <= h.start < len(final):
        raise SpcoaError(f"start state {h.start} is not one of the {len(final)} states",
                         path=path)
    return BinaryFst(h, np.array(final, np.float32), np.concatenate(src) if src else
                     np.zeros(0, np.int32), arcs, isymbols)


def read_fst_binary(path, symbols: dict | None = None, *, weights: str = "cost",
                    allow_empty: bool = False) -> Lattice:
    """One binary OpenFST lattice; labels through ``symbols`` (``read_symbols``) or, without
    them, the input symbol table the file holds."""
    fst = read_fst_file(path)
    if symbols is None:
        if fst.isymbols is None:
            raise SpcoaError("the labels of a binary FST are ids: expected a symbol table "
                             "(isyms.txt beside it)", path=path)
        symbols = {str(k): label_syllables(name, path) for k, name in fst.isymbols.items()}
    sign = SIGN[weights]
    labels = {}
    for k in np.unique(fst.arcs["ilabel"]).tolist():
        if str(k) not in symbols:
            raise SpcoaError(f"label id {k} is not in the symbol table", path=path)
        labels[k] = symbols[str(k)]
    arcs = [Arc(int(s), int(a["nextstate"]), labels[int(a["ilabel"])],
                sign * float(a["weight"])) for s, a in zip(fst.src, fst.arcs)]
    finals = {s: sign * float(w) for s, w in enumerate(fst.final) if w != np.inf}
    return from_arcs(arcs, finals, fst.header.start, path=path, allow_empty=allow_empty)


def write_fst_binary(path, lattice: Lattice, *, arc_type: str = "standard",
                     weights: str = "cost") -> None:
    """Write a lattice as a binary vector FST labelled with the ids of ``write_symbols``, one
    syllable an arc (``joined`` is not written, as in ``write_openfst``)."""
    if arc_type not in ARC_TYPES:
        raise SpcoaError(f"arc type {arc_type!r}, expected one of {', '.join(ARC_TYPES)}",
                         path=path)
    sign, offset = SIGN[weights], 2 + len(MARKERS)  # <eps>, <phi>, the markers, then the kana
    n = lattice.n_nodes

    def string(s: str) -> bytes:
        return struct.pack("<i", len(s)) + s.encode()

    out = [struct.pack("<i", FST_MAGIC), string("vector"), string(arc_type),
           struct.pack("<iiQqqq", VERSION, 0, _EXPANDED_MUTABLE, 0, n, lattice.src.size)]
    for s in range(n):
        k = np.flatnonzero(lattice.src == s)
        arcs = np.zeros(k.size, _ARC)
        arcs["ilabel"] = arcs["olabel"] = lattice.label[k] + offset
        arcs["weight"] = sign * lattice.score[k]
        arcs["nextstate"] = lattice.dst[k]
        final = sign * lattice.final[s] if np.isfinite(lattice.final[s]) else np.inf
        out += [struct.pack("<fq", final, k.size), arcs.tobytes()]
    tmp = f"{path}.tmp"
    Path(tmp).write_bytes(b"".join(out))
    Path(tmp).replace(path)
