"""Word discovery: the blocked sampler's draw is exact, Pitman-Yor seating stays consistent,
the command runs on a folder of lattices."""

import argparse
import itertools
import json

import jax
import numpy as np
import pytest
from scipy import stats

from spcoa_jax.speech import segment
from spcoa_jax.speech import command
from spcoa_jax.speech.lattice import Arc, chain, from_arcs
from spcoa_jax.speech.npylm import WordModel
from spcoa_jax.speech.openfst import write_openfst, write_symbols
from spcoa_jax.speech.pitman_yor import Restaurants
from spcoa_jax.speech.segment import best_words, candidates, links, sample_words
from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.syllables import S, kana_to_syllables

KA, KO, KI, TA = (kana_to_syllables(c)[0] for c in "かこきた")
SCORE = {(0, 1, KA): -0.2, (0, 1, KO): -1.5, (1, 2, KI): -0.1, (0, 2, KI): -2.0, (2, 3, TA): -0.3}
ORDERS = [(2, 2), (3, 3), (3, 1)]
"""(word_order, char_order): a bigram over a bigram spelling model, latticelm's trigram over a
trigram, and a trigram over a unigram spelling model (the sampler sees the spelling only
through p0, so its exactness is tested on the first two)."""


def _tiny_model(word_order=2, char_order=2, poisson=False):
    """か or こ, then き, then た; or one arc き spanning the first two (paths of 2 and 3
    syllables), and a word n-gram model that has seen some of its words, bigrams and trigrams
    in other utterances."""
    lat = from_arcs([Arc(a, b, (l,), w) for (a, b, l), w in SCORE.items()], {3: 0.0}, 0)
    (cand,), types = candidates([lat], max_word=2, beam=50.0, char_order=char_order)
    model = WordModel(types, word_order, char_order, poisson)
    wt = {tuple(t[t >= 0].tolist()): k for k, t in enumerate(types)}
    rng = np.random.default_rng(0)
    for sentence in ([(KA, KI), (TA,)], [(KA,), (KI,), (TA,)], [(KI,)], [(KA,)], [(KA,), (KI, TA)],
                     [(KO,), (KI,), (TA,)]):
        model.add(rng, [wt[w] for w in sentence])
    return cand, types, model, wt


def _paths(node=0, syllables=(), ac=0.0):
    """Every path of the tiny lattice: (syllables, summed score)."""
    if node == 3:
        return [(syllables, ac)]
    return [p for (a, b, l), w in SCORE.items() if a == node for p in _paths(b, syllables + (l,), ac + w)]


def _exact(model, wt, beta, amw, max_word=2):
    """Every path and segmentation of the tiny lattice, with its exact log weight."""
    n = model.word_order
    out = {}
    for syllables, ac in _paths():
        for cuts in itertools.product((False, True), repeat=len(syllables) - 1):
            bounds = [0, *(k + 1 for k, c in enumerate(cuts) if c), len(syllables)]
            seq = tuple(syllables[a:b] for a, b in zip(bounds, bounds[1:]))
            if max(map(len, seq)) > max_word:
                continue
            padded = [model.W] * (n - 1) + [wt[w] for w in seq] + [model.W]
            lm = sum(model.log_prob(tuple(padded[i - n + 1:i]), padded[i]) for i in range(n - 1, len(padded)))
            out[seq] = beta * amw * ac + lm
    return out


def _words(cand, types, idx):
    return tuple(tuple(int(s) for s in types[cand.wtype[k]] if s >= 0) for k in idx)


@pytest.mark.parametrize("word_order,char_order", ORDERS[:2])
def test_forward_filtering_backward_sampling_is_exact(word_order, char_order):
    cand, types, model, wt = _tiny_model(word_order, char_order)
    beta, amw = 0.8, 1.5
    exact = _exact(model, wt, beta, amw)
    assert len(exact) == 8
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
    # the draw goes through seen bigrams, BOS and EOS, and for a trigram through seen contexts
    # (BOS, BOS), (BOS, w) and (v, w) and trigrams after each
    ln = links(model, cand)
    assert ln.j2.size >= 8 and (ln.j2 < 0).any()
    if word_order == 3:
        assert (ln.pi < 0).any() and (ln.pi >= 0).any() and (ln.tp < 0).any() and (ln.tp >= 0).any()
        assert ln.beta_bos < 1
    # pool the outcomes expected fewer than 5 times (chi-square's validity), keep the rest
    rare = p * n < 5
    f_obs = np.append(observed[~rare], observed[rare].sum()) if rare.any() else observed
    f_exp = (np.append(p[~rare], p[rare].sum()) if rare.any() else p) * n
    assert stats.chisquare(f_obs, f_exp).pvalue > 1e-3
    decode = _exact(model, wt, 1.0, amw)
    assert _words(cand, types, best_words(model, cand, amw)) == max(decode, key=decode.get)


@pytest.mark.parametrize("word_order,char_order,poisson", [(2, 2, False), (3, 3, False), (2, 2, True), (3, 1, True)])
def test_remembered_base_measure_follows_the_spelling_model(word_order, char_order, poisson):
    """``add`` reuses the p0 the sampler computed (vectorized) only while the spelling model and
    the length rate are unchanged, and it equals the scalar p0."""
    cand, types, model, wt = _tiny_model(word_order, char_order, poisson)
    rng = np.random.default_rng(3)
    seated = []
    for step in range(40):
        if step % 10 == 5:
            model.resample(rng)
        sample_words(rng, model, cand)  # remembers p0 of the utterance's types
        if seated and step % 3 == 0:
            model.remove(rng, seated.pop())
        else:
            seated.append([int(w) for w in rng.integers(len(types), size=rng.integers(1, 3))])
            model.add(rng, seated[-1])
        cached = [model.log_p0(w) for w in range(model.W + 1)]
        model._known = (-1,) + model._known[1:]
        assert cached == pytest.approx([model.log_p0(w) for w in range(model.W + 1)], rel=1e-12)


@pytest.mark.parametrize("char_order", [1, 2])
def test_length_correction_is_poisson_over_the_spelling_models_lengths(char_order):
    """The NPYLM correction against brute force: p(length k) sums the spelling model over every
    syllable string of k syllables."""
    _, _, model, _ = _tiny_model(2, char_order, poisson=True)
    model.resample(np.random.default_rng(4))
    correction = model.length_correction()

    def log_spell(seq):
        prev, out = S, 0.0
        for x in (*seq, S):  # then EOW
            out += np.log(model._cell_chain(prev if char_order == 2 else 0, x)[-1])
            prev = x
        return out

    one = np.logaddexp.reduce([log_spell((a,)) for a in range(S)])
    two = np.logaddexp.reduce([log_spell((a, b)) for a in range(S) for b in range(S)])
    for k, log_pk in ((1, one), (2, two)):
        assert correction[k] == pytest.approx(stats.poisson.logpmf(k, model.rate) - log_pk, rel=1e-9)
    assert model.rate != 2.0  # resampled from its Gamma posterior
    with pytest.raises(SpcoaError, match="char_order"):
        WordModel(np.zeros((1, 2), np.int64), 2, 3, poisson=True)
    with pytest.raises(SpcoaError, match="word_order"):
        segment(jax.random.key(0), [[KA]], word_order=4)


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


@pytest.mark.parametrize("word_order,char_order", ORDERS)
def test_word_model_hierarchy_stays_consistent(word_order, char_order):
    cand, types, model, _ = _tiny_model(word_order, char_order)
    rng = np.random.default_rng(2)
    seated = [[0], [1, 2]]
    for sentence in seated:
        model.add(rng, sentence)
    for step in range(300):
        if len(seated) > 1 and rng.random() < 0.5:
            model.remove(rng, seated.pop(rng.integers(len(seated))))
        else:
            sentence = rng.integers(len(types), size=rng.integers(1, 4)).tolist()
            model.add(rng, sentence)
            seated.append(sentence)
        # every level's counts match its tables, and a table at one level is a customer at the
        # next (spelling included), and only then
        model.check()
        if step % 100 == 0:
            model.resample(rng)
    # one top-level customer per word and one for EOS, the six utterances of _tiny_model included
    assert model.words[-1].c_total.sum() == sum(len(s) + 1 for s in seated) + 18
    # the top level's predictive is the Pitman-Yor formula over its parent's
    h, w = (model.W,) * (word_order - 1), seated[0][0]
    p = model._chain(model._contexts(list(h), len(h)), w)
    r = model.words[-1]
    ctx = model.context(h)
    sizes = r.tables[ctx].get(w, [])
    assert p[-1] == pytest.approx((sum(sizes) - r.d * len(sizes) + (r.theta + r.d * r.t_total[ctx]) * p[-2])
                                  / (r.theta + r.c_total[ctx]))


def test_check_catches_a_missing_parent_customer():
    _, _, model, _ = _tiny_model(3, 3)
    model.check()
    model.words[1].tables[model.W][next(iter(model.words[1].tables[model.W]))].append(1)
    model.words[1].c_total[model.W] += 1
    model.words[1].t_total[model.W] += 1
    model.words[1].slot_c[model.words[1]._slot[model.W, next(iter(model.words[1].tables[model.W]))]] += 1
    model.words[1].slot_t[model.words[1]._slot[model.W, next(iter(model.words[1].tables[model.W]))]] += 1
    with pytest.raises(AssertionError):
        model.check()


def test_segment_methods_and_outputs():
    words = [kana_to_syllables(w) for w in ("ここ", "げんかん", "です")]
    sentence = [s for w in words for s in w]
    seg = segment(jax.random.key(0), [sentence] * 6 + [[]], method="nbest1", iterations=5)
    assert seg.O.shape == (7, len(seg.vocab)) and seg.O.dtype == np.int32
    assert seg.words[-1] == () and seg.O[-1].sum() == 0
    for ws in seg.words[:6]:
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
                         "--seeds", "2", "--iterations", "10", "--out", str(tmp_path / "out"), "--json"])
    assert command.main(args) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["PAR_sentence"]["n"] == 2 and len(result["per_seed"]["PAR_sentence"]) == 2
    # a single path: only the segmentation can err, and the delimiters are 3 of ~14 letters
    assert 0.75 < result["PAR_sentence"]["mean"] <= 1.0
    written = (tmp_path / "out" / "seed_1.txt").read_text().splitlines()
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
