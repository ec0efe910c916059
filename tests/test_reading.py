"""Reading an utterance with the learned words: the fuzzy split against brute force, a misheard
name, and the syllable features that stand beside discovered words."""

from __future__ import annotations

import numpy as np
import pytest

from spcoa_jax.speech.corpus import Corpus, with_syllable_features
from spcoa_jax.speech.reading import (
    EDIT_LOG_P,
    UNKNOWN_LOG_P,
    best_split,
    parse_words,
    text_syllables,
    word_counts,
)
from spcoa_jax.speech.syllables import syllables_to_romaji


def _levenshtein(a, b):
    d = np.arange(len(b) + 1)
    for i, x in enumerate(a, 1):
        prev, d[0] = d.copy(), i
        for j, y in enumerate(b, 1):
            d[j] = min(prev[j] + 1, d[j - 1] + 1, prev[j - 1] + (x != y))
    return int(d[-1])


def test_fuzzy_split_is_the_exact_optimum_and_scores_what_it_returns():
    """Brute force over every split, every word and every span (with its edit distance) is the
    oracle of the score; the spans returned, re-scored, give that score."""
    rng = np.random.default_rng(5)
    words = list(dict.fromkeys(tuple(rng.integers(0, 4, size=rng.integers(1, 5)))
                               for _ in range(10)))
    counts = rng.integers(1, 20, size=len(words)).astype(float)
    log_p = np.log(counts / counts.sum())
    share = 0.5
    for _ in range(5):
        s = list(rng.integers(0, 4, size=7))

        def best(i):
            if i == len(s):
                return 0.0
            options = [UNKNOWN_LOG_P + best(i + 1)]
            for j, w in enumerate(words):
                for e in range(i + 1, len(s) + 1):
                    d = _levenshtein(w, s[i:e])
                    if d <= int(len(w) * share):
                        options.append(log_p[j] + EDIT_LOG_P * d + best(e))
            return max(options)

        score, spans = best_split(s, words, counts, share)
        assert score == pytest.approx(best(0))
        covered = sum(e - b for b, e, _ in spans)
        rescored = sum(log_p[j] + EDIT_LOG_P * _levenshtein(words[j], s[b:e]) for b, e, j in spans)
        assert rescored + UNKNOWN_LOG_P * (len(s) - covered) == pytest.approx(score)
        assert all(b0 < e0 <= b1 for (b0, e0, _), (b1, _, _) in zip(spans, spans[1:]))


def test_a_misheard_name_is_found_with_edits_and_not_without():
    vocab_syl = [tuple(text_syllables(w)) for w in ("kiqchiN", "geNkaN", "da", "yo")]
    counts = np.array([5.0, 5.0, 10.0, 10.0])
    heard = text_syllables("kiqchigida")            # kiqchiN misheard: N -> gi
    assert 0 not in parse_words(heard, vocab_syl, counts)
    assert parse_words(heard, vocab_syl, counts, 0.5)[0] == 0
    # an edit costs: the exact reading wins where the string spells the word
    assert parse_words(text_syllables("geNkaNda"), vocab_syl, counts, 0.5) == [1, 2]


def test_syllable_features_count_each_syllable_of_each_utterance():
    heard = [text_syllables("kokoda"), text_syllables("dada")]
    base = Corpus(np.array([[1.0], [0.0]], np.float32), ("koko",), [tuple(text_syllables("koko"))])
    c = with_syllable_features(base, heard)
    assert c.n_words == 1 and c.vocab[0] == "koko"
    features = {v: c.O[:, j].tolist() for j, v in enumerate(c.vocab) if v.startswith("#")}
    assert features == {"#ko": [2.0, 0.0], "#da": [1.0, 2.0]}
    assert [syllables_to_romaji(s) for s in c.syllables[1:]] == ["ko", "da"]  # inventory order


def test_a_command_is_read_into_words_and_syllable_features():
    vocab = ("koko", "kiqchiN", "#ki", "#ko")
    O = word_counts(text_syllables("kokowakiqchiN"), vocab)
    np.testing.assert_array_equal(O, [1, 1, 1, 2])


def test_concept_mcl_hears_the_syllable_features_of_the_utterance():
    from spcoa_jax.localize.concept_mcl import utterances

    vocab = ("koko", "#ko", "#da")
    u = utterances(3, [1], ["koko"], vocab, syllables=[text_syllables("kokoda")])
    np.testing.assert_array_equal(np.asarray(u.O), [[0, 0, 0], [1, 2, 1], [0, 0, 0]])
    # without the heard syllables, the sentence's own
    u = utterances(3, [1], ["koko"], vocab)
    np.testing.assert_array_equal(np.asarray(u.O)[1], [1, 2, 0])
