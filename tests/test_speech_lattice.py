"""Lattice readers and writers (OpenFST text, HTK SLF), bad input, and the simulated recognizer."""

import jax
import numpy as np
import pytest

from kernels.edit_distance import levenshtein_batch
from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.htk import read_slf, write_slf
from spcoa_jax.speech.lattice import best_path, oracle_errors
from spcoa_jax.speech.lattice_folder import read_lattice_dir
from spcoa_jax.speech.openfst import read_openfst, write_openfst, write_symbols
from spcoa_jax.speech.par import _pad
from spcoa_jax.speech.recognizer import align, channel, confusion_matrix, recognize
from spcoa_jax.speech.syllables import kana_to_syllables, syllables_to_kana, vowel


def test_real_julius_lattices_read(julius_path):
    lats = read_lattice_dir(julius_path / "lattice-samples")
    assert len(lats) == 3
    gold = [l.replace(" ", "") for l in open(julius_path / "albertB_gold.txt", encoding="utf-8")]
    for lat, ref in zip(lats, gold):
        assert (lat.src < lat.dst).all() and np.isfinite(lat.score).all()
        # a multi-syllable arc (このばしょ) is a chain of syllable arcs; the lattice holds the gold
        # sentence within a few syllables
        assert oracle_errors(lat, kana_to_syllables(ref)) <= 3


def test_round_trips(tmp_path, julius_path):
    lat = read_lattice_dir(julius_path / "lattice-samples")[1]
    write_openfst(tmp_path / "a.txt", lat, encoding="shift_jis")
    write_slf(tmp_path / "a.slf", lat)
    for back in (read_openfst(tmp_path / "a.txt"), read_slf(tmp_path / "a.slf")):
        assert best_path(back) == best_path(lat) and back.src.size == lat.src.size


def _write(tmp_path, text, encoding="utf-8"):
    p = tmp_path / "000.txt"
    p.write_bytes(text.encode(encoding))
    return p


@pytest.mark.parametrize("text, match, line", [
    ("0 1 か か -1\n1 0 き き -1\n1 0\n", "cycle", 1),
    ("0 1 か か -1\n1 5 き き -1\n1 0\n", "state 5", 2),
    ("0 1 か か nan\n1 0\n", "NaN", 1),
    ("0 1 <s> <s> -1\n1 2 </s> </s> -1\n2 0\n", "empty utterance", None),
    ("0 1 xyz xyz -1\n1 0\n", "symbol", 1),
])
def test_bad_openfst(tmp_path, text, match, line):
    symbols = {"か": (kana_to_syllables("か")[0],), "き": (kana_to_syllables("き")[0],),
               "<s>": (), "</s>": ()}
    p = _write(tmp_path, text)
    with pytest.raises(SpcoaError, match=match) as err:
        read_openfst(p, symbols)
    assert str(p) in str(err.value) and err.value.line == line


def test_wrong_encoding_names_the_line(tmp_path):
    p = _write(tmp_path, "0 1 か か -1\n1 0\n", "shift_jis")
    with pytest.raises(SpcoaError, match="utf-8") as err:
        read_openfst(p, encoding="utf-8")
    assert err.value.line == 1
    assert best_path(read_openfst(p)) == kana_to_syllables("か")  # detected


def test_empty_utterance_in_a_corpus_is_kept(tmp_path):
    write_symbols(tmp_path / "isyms.txt")
    (tmp_path / "000.txt").write_text("0 1 か か -1\n1 0\n", encoding="utf-8")
    (tmp_path / "001.txt").write_text("0 1 <s> <s> -1\n1 0\n", encoding="utf-8")
    lats = read_lattice_dir(tmp_path)
    assert [l.src.size for l in lats] == [1, 0]


def test_bad_slf(tmp_path):
    p = tmp_path / "a.slf"
    p.write_text("N=2 L=1\nI=0\nI=1\nJ=0 S=0 E=3 W=か a=-1\n", encoding="utf-8")
    with pytest.raises(SpcoaError, match="node 3") as err:
        read_slf(p)
    assert err.value.line == 4


def test_recognizer_is_calibrated_on_julius(julius_path):
    """Best lattice path within ±3 points of Julius's real path (15.7 %); the 1-best about as
    much worse as the Viterbi path of Julius's lattices (31 % on these sentences' samples)."""
    gold = [kana_to_syllables(l.replace(" ", "")) for l in open(julius_path / "albertB_gold.txt", encoding="utf-8")]
    real = [kana_to_syllables(l.replace(" ", "")) for l in
            open(julius_path / "albertB_julius_lattice_path.txt", encoding="utf-8")]
    n = sum(map(len, gold))
    a, la = _pad(gold)
    b, lb = _pad(real)
    real_ser = levenshtein_batch(a, la, b, lb).sum() / n
    assert abs(real_ser - 0.1565) < 1e-3
    oracle, one_best = [], []
    for seed in range(4):
        r = recognize(jax.random.key(seed), gold)
        oracle.append(sum(oracle_errors(l, g) for l, g in zip(r.lattices, gold)) / n)
        b, lb = _pad(r.one_best)
        one_best.append(levenshtein_batch(a, la, b, lb).sum() / n)
    assert abs(np.mean(oracle) - real_ser) < 0.03
    assert np.mean(oracle) + 0.08 < np.mean(one_best) < np.mean(oracle) + 0.2
    # paths of different lengths exist: the lattice is not a sausage
    assert any(len(set(_lengths(l))) > 1 for l in r.lattices)


def test_alignment_copies_keep_the_strings_and_their_scores():
    """One copy without jitter, offset or joins is the lattice itself; an offset moves every arc
    by it; 9 copies without jitter hold several times the nodes, the same best path and oracle;
    joined arcs of two syllables add no string, only nodes no word may break at."""
    words = [kana_to_syllables(w) for w in ("ここが", "きょうゆうせき", "です")]
    plain = channel()._replace(alignments=1, offset=0.0, p_join=0.0)
    (lat,) = recognize(jax.random.key(3), [[s for w in words for s in w]], plain).lattices
    rng = np.random.default_rng(0)
    same = align(rng, lat, plain._replace(jitter=0.0))
    for a, b in zip(lat, same):
        np.testing.assert_array_equal(a, b)
    shifted = align(rng, lat, plain._replace(offset=2.5, jitter=0.0))
    np.testing.assert_allclose(shifted.score, lat.score + 2.5, rtol=1e-6)
    ref = [s for w in words for s in w]
    copied = align(rng, lat, plain._replace(alignments=9, jitter=0.0))
    assert copied.n_nodes > 4 * lat.n_nodes
    assert best_path(copied) == best_path(lat)
    assert oracle_errors(copied, ref) == oracle_errors(lat, ref)
    joined = align(rng, lat, plain._replace(jitter=0.0, p_join=1.0))
    assert lat.joined is None and joined.joined.sum() > lat.n_nodes // 2
    assert best_path(joined) == best_path(lat)
    assert oracle_errors(joined, ref) == oracle_errors(lat, ref)


def _lengths(lat):
    depth = {0: {0}}
    for s, d in sorted(zip(lat.src.tolist(), lat.dst.tolist())):
        depth.setdefault(d, set()).update(x + 1 for x in depth[s])
    return depth[lat.n_nodes - 1]


def test_confusions_keep_the_vowel_like_julius():
    c = confusion_matrix()
    same = [c[s, [t for t in range(c.shape[0]) if vowel(t) == vowel(s)]].sum()
            for s in range(c.shape[0]) if vowel(s)]
    assert 0.6 < np.mean(same) < 0.8  # Julius on albertB: 36 of 51 substitutions (0.71)
    assert syllables_to_kana([int(c[kana_to_syllables("か")[0]].argmax())]) in "がきゃかこけくぎゃ"


def test_more_noise_more_errors():
    spoken = [kana_to_syllables("ここわげんかんです")] * 40
    errs = []
    for noise in (0.5, 1.0, 2.0):
        r = recognize(jax.random.key(3), spoken, channel(noise))
        errs.append(np.mean([oracle_errors(l, s) for l, s in zip(r.lattices, spoken)]))
    assert errs[0] < errs[1] < errs[2]
