"""A folder of lattices, one file per utterance, as the Julius -> latticelm pipeline leaves it.

Utterances are the files named by a number, ``NNN.txt`` (OpenFST text) or ``NNN.fst`` (OpenFST
binary), read with the folder's ``isyms.txt``. Their order is that of ``fstlist.txt`` when the
folder has one (the list latticelm was given; its paths may be another machine's, so entries
are matched by file name), else the numbers' order. Any other file is ignored.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import NamedTuple

from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.lattice import Lattice
from spcoa_jax.speech.openfst import SYMBOLS_FILE, read_openfst, read_symbols
from spcoa_jax.speech.openfst_binary import read_fst_binary
from spcoa_jax.speech.textio import read_lines

FSTLIST = "fstlist.txt"
FORMATS = ("auto", "txt", "fst")
"""Which file of an utterance is read: "auto" the text one where there is one, else the binary."""
_UTTERANCE = re.compile(r"(\d+)\.(txt|fst)")


class LatticeCorpus(NamedTuple):
    lattices: list[Lattice]
    files: tuple[Path, ...]   # the file read for each utterance
    order: str                # where the order came from: "fstlist.txt" or "file numbers"


def utterance_files(folder: Path) -> dict[int, dict[str, Path]]:
    """Utterance number -> {"txt" | "fst": its file} for the numbered files of the folder."""
    found: dict[int, dict[str, Path]] = {}
    for path in sorted(folder.iterdir()):
        m = _UTTERANCE.fullmatch(path.name)
        if not m or not path.is_file():
            continue
        number, kind = int(m.group(1)), m.group(2)
        if kind in found.setdefault(number, {}):
            raise SpcoaError(f"two files for utterance {number}: "
                             f"{found[number][kind].name} and {path.name}", path=folder)
        found[number][kind] = path
    return found


def list_order(path: Path, numbers: set[int], encoding: str | None = None) -> list[int]:
    """The utterance numbers in the order ``fstlist.txt`` lists them (matched by file name);
    it must list every numbered file of the folder once."""
    order: list[int] = []
    for n, raw in enumerate(read_lines(path, encoding), 1):
        entry = raw.strip()
        if not entry:
            continue
        name = entry.replace("\\", "/").rsplit("/", 1)[-1]
        m = _UTTERANCE.fullmatch(name)
        if not m:
            raise SpcoaError(f"expected a path ending in NNN.fst or NNN.txt, got {entry!r}",
                             path=path, line=n)
        number = int(m.group(1))
        if number not in numbers:
            raise SpcoaError(f"{name} is not in the folder", path=path, line=n)
        if number in order:
            raise SpcoaError(f"{name} is listed twice", path=path, line=n)
        order.append(number)
    unlisted = sorted(numbers - set(order))
    if unlisted:
        raise SpcoaError(f"lists {len(order)} utterances; the folder also holds "
                         f"{', '.join(f'{k:03d}' for k in unlisted[:5])}"
                         f"{' …' if len(unlisted) > 5 else ''}", path=path)
    return order


def _pick(files: dict[str, Path], fmt: str, number: int, folder: Path) -> Path:
    kind = ("txt" if "txt" in files else "fst") if fmt == "auto" else fmt
    if kind not in files:
        other = next(iter(files.values())).name
        raise SpcoaError(f"utterance {number} has no .{kind} file, only {other} (read it with "
                         f"the lattice format 'auto')", path=folder)
    return files[kind]


def read_lattice_folder(folder, *, fmt: str = "auto", encoding: str | None = None,
                        weights: str = "cost") -> LatticeCorpus:
    """Every utterance of a lattice folder, in ``fstlist.txt``'s order or by number.

    ``fmt``: one of ``FORMATS``. An utterance with no syllable is kept as an empty lattice,
    so a corpus survives it.
    """
    folder = Path(folder)
    if fmt not in FORMATS:
        raise SpcoaError(f"lattice format {fmt!r}, expected one of {', '.join(FORMATS)}",
                         key="lattice_format")
    if not folder.is_dir():
        raise SpcoaError("expected a folder of lattices (NNN.txt or NNN.fst)", path=folder)
    found = utterance_files(folder)
    if not found:
        raise SpcoaError("no lattice files (NNN.txt or NNN.fst) in the folder", path=folder)
    listed = folder / FSTLIST
    order = (list_order(listed, set(found), encoding) if listed.is_file() else sorted(found))
    files = tuple(_pick(found[k], fmt, k, folder) for k in order)
    sym_path = folder / SYMBOLS_FILE
    symbols = read_symbols(sym_path, encoding) if sym_path.is_file() else None
    lattices = [read_fst_binary(p, symbols, weights=weights, allow_empty=True) if p.suffix == ".fst"
                else read_openfst(p, symbols, encoding=encoding, weights=weights, allow_empty=True)
                for p in files]
    return LatticeCorpus(lattices, files, FSTLIST if listed.is_file() else "file numbers")


def read_lattice_dir(folder, *, encoding: str | None = None, weights: str = "cost",
                     fmt: str = "auto") -> list[Lattice]:
    """The lattices of :func:`read_lattice_folder`."""
    return read_lattice_folder(folder, fmt=fmt, encoding=encoding, weights=weights).lattices


def corpus_report(corpus: LatticeCorpus) -> dict:
    """What a command's JSON says of the lattices it read: how many of each kind, and whence
    their order."""
    kinds = [p.suffix[1:] for p in corpus.files]
    return {"lattices": {"utterances": len(kinds), "order": corpus.order,
                         **{k: kinds.count(k) for k in ("txt", "fst") if k in kinds}}}
