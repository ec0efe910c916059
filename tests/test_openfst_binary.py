"""Binary OpenFST lattices against their text twins, and lattice folders as the authors'
pipeline leaves them (fstlist.txt, NNN.txt / NNN.fst, other files)."""

from __future__ import annotations

import shutil
import struct

import numpy as np
import pytest

from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.lattice_folder import read_lattice_folder
from spcoa_jax.speech.openfst import read_openfst, read_symbols, write_openfst, write_symbols
from spcoa_jax.speech.openfst_binary import (
    FST_MAGIC,
    SYMBOLS_MAGIC,
    read_fst_binary,
    read_fst_file,
    write_fst_binary,
)
from spcoa_jax.speech.syllables import kana_to_syllables
from spcoa_jax.speech.textio import read_lines


def _text_arcs(path, ids):
    """A text lattice's arcs (src, dst, ilabel, olabel, float32 weight) and finals, its states
    numbered in order of first appearance, as fstcompile numbers them."""
    number, arcs, finals = {}, [], {}
    for line in read_lines(path):
        f = line.split()
        for s in f[:2] if len(f) >= 4 else f[:1]:
            number.setdefault(int(s), len(number))
        if len(f) == 5:
            arcs.append((number[int(f[0])], number[int(f[1])], ids[f[2]], ids[f[3]],
                         float(np.float32(f[4]))))
        elif f:
            finals[number[int(f[0])]] = float(np.float32(f[1] if len(f) == 2 else 0.0))
    return sorted(arcs, key=lambda a: a[0]), finals, len(number)


def test_shared_binaries_hold_their_text_twins(step30_path):
    folder = step30_path / "fst_gmm"
    ids = {line.split()[0]: int(line.split()[1]) for line in read_lines(folder / "isyms.txt")
           if line.split()}
    binaries = sorted(folder.glob("*.fst"))
    assert len(binaries) == 30
    for path in binaries:
        fst = read_fst_file(path)
        assert (fst.header.fst_type, fst.header.arc_type, fst.header.version) == (
            "vector", "standard", 2)
        arcs, finals, states = _text_arcs(path.with_suffix(".txt"), ids)
        # same arcs (state by state, in the text's order) and the same float32 weights
        assert list(zip(fst.src.tolist(), fst.arcs["nextstate"].tolist(),
                        fst.arcs["ilabel"].tolist(), fst.arcs["olabel"].tolist(),
                        fst.arcs["weight"].tolist())) == arcs, path.name
        assert {s: float(w) for s, w in enumerate(fst.final) if w != np.inf} == finals
        assert len(fst.final) == states and fst.header.start == 0


def test_binary_and_text_give_the_same_lattices(step30_path):
    folder = step30_path / "fst_gmm"
    text = read_lattice_folder(folder, fmt="txt")
    binary = read_lattice_folder(folder, fmt="fst")
    assert [p.name for p in binary.files] == [f"{k:03d}.fst" for k in range(30)]
    assert text.order == binary.order == "fstlist.txt"
    for a, b in zip(text.lattices, binary.lattices):
        for field in ("src", "dst", "label"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        # marker arcs folded in: sums of the text's decimals vs of the binary's float32 values
        for field in ("score", "final"):
            np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=1e-6,
                                       atol=1e-6)


def test_binaries_alone_are_read(step30_path, tmp_path):
    for path in (step30_path / "fst_gmm").glob("*"):
        if path.suffix == ".fst" or path.name in ("isyms.txt", "fstlist.txt"):
            shutil.copy(path, tmp_path / path.name)
    corpus = read_lattice_folder(tmp_path)
    assert len(corpus.lattices) == 30 and {p.suffix for p in corpus.files} == {".fst"}
    assert all(lat.src.size > 0 for lat in corpus.lattices)
    with pytest.raises(SpcoaError, match=r"utterance 0 has no .txt file, only 000.fst"):
        read_lattice_folder(tmp_path, fmt="txt")


@pytest.fixture(scope="module")
def sample(julius_path):
    folder = julius_path / "lattice-samples"
    return read_openfst(folder / "001.txt", read_symbols(folder / "isyms.txt"))


@pytest.mark.parametrize("arc_type", ["standard", "log"])
def test_write_read_round_trip(tmp_path, sample, arc_type):
    write_symbols(tmp_path / "isyms.txt")
    write_fst_binary(tmp_path / "a.fst", sample, arc_type=arc_type)
    assert read_fst_file(tmp_path / "a.fst").header.arc_type == arc_type
    back = read_fst_binary(tmp_path / "a.fst", read_symbols(tmp_path / "isyms.txt"))
    for a, b in zip(sample[:5], back[:5]):  # syllables and scores; not where words may break
        np.testing.assert_array_equal(a, b)


HEADER = 4 + (4 + 6) + (4 + 8) + 4 + 4 + 8 + 24
"""Bytes of a header with fst type "vector" and arc type "standard"."""
FLAGS_AT = HEADER - 8 - 24 - 4


def _symbol_table(names):
    def string(s):
        return struct.pack("<i", len(s.encode())) + s.encode()
    body = b"".join(string(n) + struct.pack("<q", k) for k, n in enumerate(names))
    return (struct.pack("<i", SYMBOLS_MAGIC) + string("isyms") +
            struct.pack("<qq", len(names), len(names)) + body)


def test_symbol_table_inside_the_file(tmp_path, sample):
    """An FST compiled with its symbols (flag 1) carries them: no isyms.txt needed."""
    write_symbols(tmp_path / "isyms.txt")
    names = [line.split()[0] for line in read_lines(tmp_path / "isyms.txt")]
    write_fst_binary(tmp_path / "a.fst", sample)
    data = (tmp_path / "a.fst").read_bytes()
    patched = (data[:FLAGS_AT] + struct.pack("<i", 1) + data[FLAGS_AT + 4:HEADER] +
               _symbol_table(names) + data[HEADER:])
    (tmp_path / "b.fst").write_bytes(patched)
    back = read_fst_binary(tmp_path / "b.fst")
    np.testing.assert_array_equal(back.label, sample.label)
    with pytest.raises(SpcoaError, match=r"a.fst: the labels of a binary FST are ids"):
        read_fst_binary(tmp_path / "a.fst")


def _corrupt(data, what):
    if what == "magic":
        return struct.pack("<i", 1234) + data[4:]
    if what == "const":
        return data[:4] + struct.pack("<i", 6) + b"const " + data[14:]
    if what == "arc type":
        return data[:14] + struct.pack("<i", 8) + b"log64   " + data[26:]
    if what == "aligned":  # the flags, after magic, "vector", "standard" and the version
        return data[:30] + struct.pack("<i", 4) + data[34:]
    if what == "truncated":
        return data[:-5]
    if what == "trailing":
        return data + b"\0\0\0"
    if what == "nextstate":  # of the first arc: after the header, a final weight, a count
        at = HEADER + 4 + 8 + 12
        return data[:at] + struct.pack("<i", 999) + data[at + 4:]
    raise KeyError(what)


@pytest.mark.parametrize("what, match", [
    ("magic", f"not an OpenFST binary: magic 1234, expected {FST_MAGIC}"),
    ("const", "fst type 'const ', expected 'vector'"),
    ("arc type", "arc type 'log64   ', expected one of standard, log"),
    ("aligned", "an aligned OpenFST binary"),
    ("truncated", r"truncated OpenFST binary: .* of state"),
    ("trailing", "3 bytes after the last of the"),
    ("nextstate", "leads to state 999"),
])
def test_bad_binaries_name_the_file_and_problem(tmp_path, sample, what, match):
    write_symbols(tmp_path / "isyms.txt")
    write_fst_binary(tmp_path / "a.fst", sample)
    path = tmp_path / "000.fst"
    path.write_bytes(_corrupt((tmp_path / "a.fst").read_bytes(), what))
    with pytest.raises(SpcoaError, match=match) as err:
        read_fst_binary(path, read_symbols(tmp_path / "isyms.txt"))
    assert str(path) in str(err.value)


def test_label_outside_the_symbol_table(tmp_path, sample):
    write_fst_binary(tmp_path / "a.fst", sample)
    symbols = {"0": (), "2": ()}
    with pytest.raises(SpcoaError, match=r"a.fst: label id \d+ is not in the symbol table"):
        read_fst_binary(tmp_path / "a.fst", symbols)


def _lattice(kana):
    from spcoa_jax.speech.lattice import chain
    return chain(kana_to_syllables(kana), -1.0)


def _mixed_folder(folder):
    """000.txt, 001.fst, 002.txt + 002.fst, a README, notes, isyms.txt and an fstlist.txt with
    another machine's paths in its own order."""
    write_symbols(folder / "isyms.txt")
    write_openfst(folder / "000.txt", _lattice("ここ"))
    write_fst_binary(folder / "001.fst", _lattice("げんかん"))
    write_openfst(folder / "002.txt", _lattice("だいどころ"))
    write_fst_binary(folder / "002.fst", _lattice("だいどころ"))
    (folder / "README.md").write_text("lattices\n")
    (folder / "notes.txt").write_text("not a lattice\n")
    (folder / "fstlist.txt").write_text("/home/akira/data/002.fst\nC:\\data\\000.fst\n001.fst\n")
    return folder


def test_mixed_folder_in_fstlist_order(tmp_path):
    corpus = read_lattice_folder(_mixed_folder(tmp_path))
    assert [p.name for p in corpus.files] == ["002.txt", "000.txt", "001.fst"]
    assert corpus.order == "fstlist.txt"
    spoken = [kana_to_syllables(k) for k in ("だいどころ", "ここ", "げんかん")]
    assert [lat.label.tolist() for lat in corpus.lattices] == spoken
    with pytest.raises(SpcoaError, match="utterance 0 has no .fst file, only 000.txt"):
        read_lattice_folder(tmp_path, fmt="fst")
    (tmp_path / "fstlist.txt").unlink()
    corpus = read_lattice_folder(tmp_path)
    assert [p.name for p in corpus.files] == ["000.txt", "001.fst", "002.txt"]
    assert corpus.order == "file numbers"


@pytest.mark.parametrize("fstlist, match, line", [
    ("002.fst\n000.fst\n", r"fstlist.txt: lists 2 utterances; the folder also holds 001", None),
    ("002.fst\n000.fst\n003.fst\n001.fst\n", r"fstlist.txt: line 3: 003.fst is not in the folder",
     3),
    ("002.fst\n002.fst\n", r"fstlist.txt: line 2: 002.fst is listed twice", 2),
    ("002.fst\nlattice.bin\n", r"line 2: expected a path ending in NNN.fst or NNN.txt", 2),
])
def test_bad_fstlist(tmp_path, fstlist, match, line):
    _mixed_folder(tmp_path)
    (tmp_path / "fstlist.txt").write_text(fstlist)
    with pytest.raises(SpcoaError, match=match) as err:
        read_lattice_folder(tmp_path)
    assert err.value.line == line


def test_folder_without_utterances_or_with_two_files_for_one(tmp_path):
    (tmp_path / "notes.txt").write_text("x\n")
    with pytest.raises(SpcoaError, match="no lattice files"):
        read_lattice_folder(tmp_path)
    write_openfst(tmp_path / "1.txt", _lattice("ここ"))
    write_openfst(tmp_path / "001.txt", _lattice("ここ"))
    with pytest.raises(SpcoaError, match="two files for utterance 1: 001.txt and 1.txt"):
        read_lattice_folder(tmp_path)
    with pytest.raises(SpcoaError, match="key 'lattice_format'"):
        read_lattice_folder(tmp_path, fmt="slf")
