"""Syllable inventory, kana/romaji conversion, PAR and the batched edit distance."""

import numpy as np
import pytest

from kernels.edit_distance import levenshtein_batch
from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.par import name_par, par_batch
from spcoa_jax.speech.syllables import (
    KANA,
    PHONEMES,
    S,
    kana_to_syllables,
    romaji_to_syllables,
    syllables_to_kana,
    syllables_to_romaji,
)


def test_inventory_is_the_julius_dictionary(julius_path):
    entries = {}
    for line in open(julius_path / "syllables_web000.htkdic", encoding="utf-8-sig"):
        f = line.rstrip("\n").split("\t")
        if not f[1].startswith("[<"):
            entries[f[1].strip("[]")] = tuple(f[2].split())
    assert S == 115 and dict(zip(KANA, PHONEMES)) == entries


def test_every_corpus_sentence_converts_without_loss(sigverse_path, julius_path):
    files = [sigverse_path / "Data_words_jp.csv", julius_path / "albertB_gold.txt",
             julius_path / "albertB_julius_lattice_path.txt"]
    n = 0
    for f in files:
        for line in open(f, encoding="utf-8"):
            for w in line.split():
                s = kana_to_syllables(w)
                assert syllables_to_kana(s) == w
                assert romaji_to_syllables(syllables_to_romaji(s)) == s
                n += 1
    assert n > 400


def test_paper_romaji():
    assert syllables_to_romaji(kana_to_syllables("げんかん")) == "geNkaN"
    assert syllables_to_romaji(kana_to_syllables("きっちん")) == "kiqchiN"
    assert syllables_to_romaji(kana_to_syllables("テーブル")) == "teeburu"
    assert syllables_to_kana(romaji_to_syllables("daidokoro")) == "だいどころ"
    with pytest.raises(SpcoaError, match="not a kana"):
        kana_to_syllables("abc")


def _lev(a, b):
    d = np.arange(len(b) + 1)
    for i, x in enumerate(a, 1):
        prev, d = d, np.empty_like(d)
        d[0] = i
        for j, y in enumerate(b, 1):
            d[j] = min(prev[j] + 1, d[j - 1] + 1, prev[j - 1] + (x != y))
    return d[-1]


def test_levenshtein_matches_dynamic_programming():
    rng = np.random.default_rng(0)
    a = rng.integers(0, 3, (64, 9))
    b = rng.integers(0, 3, (64, 7))
    la = rng.integers(0, 10, 64)
    lb = rng.integers(0, 8, 64)
    got = np.asarray(levenshtein_batch(a, la, b, lb))
    want = [_lev(a[k, :la[k]], b[k, :lb[k]]) for k in range(64)]
    assert got.tolist() == want


def test_par_counts_the_delimiter():
    ref = [tuple(romaji_to_syllables(w)) for w in "geNkaN wa kochira desu".split()]
    hyp = [tuple(romaji_to_syllables(w)) for w in "geNkaN wakochiradesu".split()]
    # 21 letters (18 phonemes + 3 delimiters); the hypothesis lacks 2 delimiters
    np.testing.assert_allclose(par_batch([ref, ref], [hyp, ref]), [1 - 2 / 21, 1.0], rtol=1e-6)
    word = tuple(romaji_to_syllables("daidokoro"))
    assert name_par([tuple(romaji_to_syllables("kiqchiN")), word], word) == 1.0
