"""Word discovery: the blocked sampler's draw is exact, Pitman-Yor seating stays consistent,
the command runs on a folder of lattices."""

import argparse
import json

import jax
import numpy as np
import pytest
from scipy import stats

from spcoa_jax.cli import segment as command
from spcoa_jax.speech import segment
from spcoa_jax.speech.lattice import Arc, chain, from_arcs
from spcoa_jax.speech.npylm import WordModel
from spcoa_jax.speech.openfst import write_openfst, write_symbols
from spcoa_jax.speech.pitman_yor import Restaurants
from spcoa_jax.speech.segment import _seen_pairs, best_words, candidates, sample_words
from spcoa_jax.speech.syllables import kana_to_syllables

KA, KO, KI = (kana_to_syllables(c)[0] for c in "かこき")
SCORE = {(0, 1, KA): -0.2, (0, 1, KO): -1.5, (1, 2, KI): -0.1, (0, 2, KI): -2.0}


def _tiny_model():
    """か or こ, then き; or one arc き spanning both (paths of 1 and 2 syllables), and a word
    bigram model that has seen some of its words and bigrams in other utterances."""
    lat = from_arcs([Arc(a, b, (l,), w) for (a, b, l), w in SCORE.items()], {2: 0.0}, 0)
    (cand,), types = candidates([lat], max_word=2, beam=50.0)
    model = WordModel(types)
    wt = {tuple(t[t >= 0].tolist()): k for k, t in enumerate(types)}
    rng = np.random.default_rng(0)
    for sentence in ([(KA, KI)], [(KA,), (KI,)], [(KI,)], [(KA,)], [(KA,), (KI,)]):
        model.add(rng, [wt[w] for w in sentence])
    return cand, types, model, wt


def _exact(model, wt, beta, amw):
    """Every path and segmentation of the tiny lattice, with its exact log weight."""
    def log_lm(seq):
        ws = [wt[w] for w in seq]
        return sum(model.log_prob(v, w) for v, w in zip([model.W, *ws], [*ws, model.W]))
    out = {}
    for first in (KA, KO):
        ac = beta * amw * (SCORE[0, 1, first] + SCORE[1, 2, KI])
        out[((first,), (KI,))] = ac + log_lm([(first,), (KI,)])
        out[((first, KI),)] = ac + log_lm([(first, KI)])
    out[((KI,),)] = beta * amw * SCORE[0, 2, KI] + log_lm([(KI,)])
    return out


def _words(cand, types, idx):
    return tuple(tuple(int(s) for s in types[cand.wtype[k]] if s >= 0) for k in idx)


def test_forward_filtering_backward_sampling_is_exact():
    cand, types, model, wt = _tiny_model()
    beta, amw = 0.8, 1.5
    exact = _exact(model, wt, beta, amw)
    keys = list(exact)
    p = np.exp(np.array([exact[k] for k in keys]))
    p /= p.sum()
    rng = np.random.default_rng(1)
    n = 20000
    counts = dict.fromkeys(keys, 0)
    for _ in range(n):
        counts[_words(cand, types, sample_words(rng, model, cand, beta, amw))] += 1
    observed = np.array([counts[k] for k in keys])
    assert observed.sum() == n
    assert _seen_pairs(model, cand)[0].size >= 4  # the draw goes through seen bigrams, BOS and EOS
    assert stats.chisquare(observed, p * n).pvalue > 1e-3
    assert _words(cand, types, best_words(model, cand, amw)) == max(exact, key=exact.get)


# か き at two alignments (through node 1 or node 2), or こ: the two paths of か き are one
# candidate of the word かき (0 -> 3), but two different pairs of words か | き
ALIGN = {(0, 1, KA): -0.3, (1, 3, KI): -0.4, (0, 2, KA): -1.1, (2, 3, KI): -0.2, (0, 3, KO): -1.0}


def _exact_aligned(model, wt, scale):
    """Exact log weights of the words of the ``ALIGN`` lattice, path by path: each path's
    likelihood raised to ``scale``, summed over the paths of the same words."""
    def log_lm(seq):
        ws = [wt[w] for w in seq]
        return sum(model.log_prob(v, w) for v, w in zip([model.W, *ws], [*ws, model.W]))
    via = [ALIGN[0, 1, KA] + ALIGN[1, 3, KI], ALIGN[0, 2, KA] + ALIGN[2, 3, KI]]
    return {((KA, KI),): np.logaddexp(*(scale * np.array(via))) + log_lm([(KA, KI)]),
            ((KA,), (KI,)): np.logaddexp(*(scale * np.array(via))) + log_lm([(KA,), (KI,)]),
            ((KO,),): scale * ALIGN[0, 3, KO] + log_lm([(KO,)])}


@pytest.mark.parametrize("beta", [1.0, 0.5])
def test_alignments_of_one_word_are_summed(beta):
    lat = from_arcs([Arc(a, b, (l,), w) for (a, b, l), w in ALIGN.items()], {3: 0.0}, 0)
    (cand,), types = candidates([lat], max_word=2, beam=50.0)
    (unmerged,), _ = candidates([lat], max_word=2, beam=50.0, merge=False)
    assert cand.start.size == unmerged.start.size - 1  # the two paths of かき became one
    model = WordModel(types)
    wt = {tuple(t[t >= 0].tolist()): k for k, t in enumerate(types)}
    rng = np.random.default_rng(0)
    for sentence in ([(KA, KI)], [(KA,), (KI,)], [(KO,)]):
        model.add(rng, [wt[w] for w in sentence])
    exact = _exact_aligned(model, wt, beta)
    keys = list(exact)
    p = np.exp(np.array([exact[k] for k in keys]))
    p /= p.sum()
    n = 20000
    counts = dict.fromkeys(keys, 0)
    for _ in range(n):
        counts[_words(cand, types, sample_words(rng, model, cand, beta))] += 1
    assert stats.chisquare(np.array([counts[k] for k in keys]), p * n).pvalue > 1e-3
    # the decoding takes the best path, as without merging
    assert _words(cand, types, best_words(model, cand)) == _words(unmerged, types, best_words(model, unmerged))


def test_no_word_begins_or_ends_inside_an_arc_of_several_syllables():
    """こちら as one arc (the recognizer's dictionary word), then が: こ | ちら is no candidate."""
    ko, chi, ra, ga = kana_to_syllables("こちらが")
    lat = from_arcs([Arc(0, 1, (ko, chi, ra), -0.5), Arc(1, 2, (ga,), -0.1)], {2: 0.0}, 0)
    assert lat.joined is not None and lat.joined.sum() == 2
    (cand,), types = candidates([lat], max_word=4, beam=50.0)
    words = {tuple(int(s) for s in types[w] if s >= 0) for w in cand.wtype[:cand.offsets[-2]]}
    assert words == {(ko, chi, ra), (ga,), (ko, chi, ra, ga)}
    (split,), types = candidates([lat], max_word=4, beam=50.0, whole_arcs=False)
    assert (ko,) in {tuple(int(s) for s in types[w] if s >= 0) for w in split.wtype[:split.offsets[-2]]}


def test_remembered_base_measure_follows_the_spelling_model():
    """``add`` reuses the p0 the sampler computed only while the spelling model is unchanged."""
    cand, types, model, wt = _tiny_model()
    rng = np.random.default_rng(3)
    seated = []
    for step in range(40):
        sample_words(rng, model, cand)  # remembers p0 of the utterance's types
        if seated and step % 3 == 0:
            model.remove(rng, seated.pop())
        else:
            seated.append([int(w) for w in rng.integers(len(types), size=rng.integers(1, 3))])
            model.add(rng, seated[-1])
        cached = [model.log_p0(w) for w in range(model.W + 1)]
        model._known = (-1,) + model._known[1:]
        assert cached == pytest.approx([model.log_p0(w) for w in range(model.W + 1)], rel=1e-12)


@pytest.mark.parametrize("dense", [True, False])
def test_seating_stays_consistent(dense):
    rng = np.random.default_rng(1)
    r = Restaurants(3, 5, d=0.4, theta=0.7, dense=dense)
    seated = []
    for step in range(3000):
        if seated and rng.random() < 0.45:
            h, w = seated.pop(rng.integers(len(seated)))
            r.remove(rng, h, w)
        else:
            h, w = int(rng.integers(3)), int(rng.integers(5))
            r.add(rng, h, w, 0.2)
            seated.append((h, w))
        r.check()
        if step % 500 == 0:
            r.resample(rng)
            assert 0 < r.d < 1 and r.theta > 0
    assert r.c_total.sum() == len(seated)
    if seated:
        h, w = seated[0]
        sizes = r.tables[h][w]
        want = (sum(sizes) - r.d * len(sizes) + (r.theta + r.d * r.t_total[h]) * 0.3) / (r.theta + r.c_total[h])
        assert r.predictive1(h, w, 0.3) == pytest.approx(want)


def test_word_model_hierarchy_stays_consistent():
    cand, types, model, _ = _tiny_model()
    rng = np.random.default_rng(2)
    seated = [[0], [1, 2]]
    for sentence in seated:
        model.add(rng, sentence)
    for _ in range(300):
        if len(seated) > 1 and rng.random() < 0.5:
            model.remove(rng, seated.pop(rng.integers(len(seated))))
        else:
            sentence = rng.integers(len(types), size=rng.integers(1, 4)).tolist()
            model.add(rng, sentence)
            seated.append(sentence)
        for level in (model.word2, model.word1, model.bigram, model.unigram):
            level.check()
        # a table at one level is a customer at the next, and only then
        for w in range(model.W + 1):
            assert model.word1.customers(w) == model.word2.tables_of(w)
        assert model.bigram.c_total.sum() == sum(((types[w] >= 0).sum() + 1) * model.word1.t[0, w]
                                                 for w in range(model.W))
        assert model.unigram.c_total.sum() == model.bigram.t_total.sum()
    # one bigram customer per word and one for EOS, the five utterances of _tiny_model included
    assert model.word2.c_total.sum() == sum(len(s) + 1 for s in seated) + 12


def test_segment_methods_and_outputs():
    words = [kana_to_syllables(w) for w in ("ここ", "げんかん", "です")]
    sentence = [s for w in words for s in w]
    seg = segment(jax.random.key(0), [sentence] * 6 + [[]], method="nbest1", iterations=5)
    assert seg.O.shape == (7, len(seg.vocab)) and seg.O.dtype == np.int32
    assert seg.words[-1] == () and seg.O[-1].sum() == 0
    for ws in seg.words[:6]:
        assert [s for w in ws for s in w] == sentence
    moved = segment(jax.random.key(1), [sentence] * 6 + [[]], method="nbest1", iterations=5, type_moves=20)
    for ws in moved.words[:6]:  # type moves re-segment, never re-spell
        assert [s for w in ws for s in w] == sentence
    bos = segment(jax.random.key(0), [sentence], method="bos")
    assert bos.words[0] == tuple((s,) for s in sentence) and bos.O.sum() == len(sentence)
    with pytest.raises(Exception, match="method"):
        segment(jax.random.key(0), [sentence], method="nope")


def test_command_on_a_lattice_folder(tmp_path, capsys):
    lattices = tmp_path / "lattices"
    lattices.mkdir()
    write_symbols(lattices / "isyms.txt")
    text = ["ここ は げんかん です", "げんかん です", "ここ は げんかん"] * 3
    for n, line in enumerate(text):
        write_openfst(lattices / f"{n:03d}.txt", chain(kana_to_syllables(line.replace(" ", "")), -0.1),
                      encoding="shift_jis")
    reference = tmp_path / "ref.txt"
    reference.write_bytes("\n".join(text).encode("shift_jis"))
    p = argparse.ArgumentParser()
    command.add_arguments(p)
    args = p.parse_args(["--lattices", str(lattices), "--reference", str(reference), "--method", "lattice",
                         "--seeds", "2", "--iterations", "10", "--out", str(tmp_path / "out"), "--json",
                         "--type-moves", "5", "--seed-offset", "1"])
    assert command.main(args) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["PAR_sentence"]["n"] == 2 and len(result["per_seed"]["PAR_sentence"]) == 2
    # a single path: only the segmentation can err, and the delimiters are 3 of ~14 letters
    assert 0.75 < result["PAR_sentence"]["mean"] <= 1.0
    assert result["seed_offset"] == 1 and len(result["per_seed"]["words_per_utterance"]) == 2
    written = (tmp_path / "out" / "seed_2.txt").read_text().splitlines()
    assert len(written) == len(text) and "".join(written[1].split()) == "geNkaNdesu"
    bad = tmp_path / "short.txt"
    bad.write_text("ここ\n", encoding="utf-8")
    args.reference = bad
    with pytest.raises(Exception, match="1 transcripts for 9 lattices"):
        command.main(args)


def test_bench_corpus_repeats_sentences_with_fresh_noise(sigverse_path, monkeypatch):
    from spcoa_jax.speech import bench
    from spcoa_jax.speech.lattice import oracle_errors
    from spcoa_jax.world.spcodataset import load_spcodataset
    spoken = [kana_to_syllables(s.replace(" ", "")) for s in load_spcodataset(sigverse_path).sentences]
    monkeypatch.setattr(bench, "_CHUNK", 50)  # two recognizer calls
    lats = bench.simulated_corpus(jax.random.key(0), 95)
    assert len(lats) == 95
    own = np.array([oracle_errors(l, spoken[k % 90]) for k, l in enumerate(lats)])
    other = np.array([oracle_errors(l, spoken[(k + 1) % 90]) for k, l in enumerate(lats)])
    assert own.sum() < 0.3 * sum(len(spoken[k % 90]) for k in range(95))
    assert (own < other).mean() > 0.9  # each lattice is its own sentence heard, not a neighbour's
    copies = [(lats[k], lats[k + 90]) for k in range(5)]
    assert any(a.src.size != b.src.size or not np.array_equal(a.label, b.label) for a, b in copies)
