"""Speech in one trial: the teaching sentences recognized once and segmented per method, and
the held-out test utterances recognized and read with each method's learned words.

Also holds the stage numbers every part of a trial folds into the trial's key.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import jax
import numpy as np

from spcoa_jax.speech.corpus import Corpus, with_syllable_features
from spcoa_jax.speech.lattice import best_path, chain
from spcoa_jax.speech.online_segment import segment_online
from spcoa_jax.speech.par import par_batch
from spcoa_jax.speech.reading import parse_words
from spcoa_jax.speech.recognizer import channel, recognize
from spcoa_jax.speech.segment import METHODS, Segmentation, segment
from spcoa_jax.speech.syllables import kana_to_syllables, romaji_to_syllables

# Stage numbers folded into a trial's key.
WORLD, SMOOTH, RECOGNIZE, SEGMENT, FIT, HEAR, LOCALIZE = range(7)


class Heard(NamedTuple):
    """One (trial, method) of speech: the learning corpus and the test utterances' words."""

    segmentation: Segmentation
    word_syllables: list             # per vocabulary entry, its syllables
    par_sentence: float
    test_words: tuple                # per test utterance, its learned words (romaji, spaced)
    seconds: float
    n_words: int                     # the vocabulary's words; syllable features after them
    test_syllables: tuple | None     # with syllable features: per test utterance, its 1-best


def hear(config, key, inp, methods) -> dict[str, Heard]:
    """Recognize the trial's sentences once (or take the dataset's real lattices), segment them
    per method (shared by SpCoA and DPM; with ``learning.online`` one utterance at a time), and
    recognize the test utterances of a trial that is localized, read with each method's learned
    words (a dataset records no test utterances: the simulated recognizer hears them)."""
    ch = channel(config.speech.noise)
    spoken = [[s for w in ws for s in w] for ws in inp.reference]
    lattices = (inp.lattices if inp.lattices is not None else
                recognize(jax.random.fold_in(key, RECOGNIZE), spoken, ch).lattices)
    test_best = []
    if inp.localizes:
        test = [kana_to_syllables("".join(s.split())) for s in inp.test.test_sentences]
        test_best = [best_path(l)
                     for l in recognize(jax.random.fold_in(key, HEAR), test, ch).lattices]
    out = {}
    features = (config.learning.syllable_features if config.learning.online
                else config.speech.syllable_features)
    for method in methods:
        start = time.perf_counter()
        k_seg = jax.random.fold_in(jax.random.fold_in(key, SEGMENT), METHODS.index(method))
        if config.learning.online and method != "bos":  # a bag of syllables is online as is
            seg = segment_online(k_seg, lattices if method == "lattice" else
                                 [chain(best_path(lat)) for lat in lattices],
                                 lag=config.learning.lag, sweeps=config.learning.segment_sweeps)
        else:
            seg = segment(k_seg, lattices, method=method, iterations=config.speech.iterations,
                          type_moves=config.speech.type_moves)
        syllables = [tuple(romaji_to_syllables(v)) for v in seg.vocab]
        par = float(par_batch(inp.reference, seg.words).mean())
        counts = np.asarray(seg.O).sum(0)
        words = tuple(" ".join(seg.vocab[j] for j in parse_words(b, syllables, counts))
                      for b in test_best)
        n_words, test_syllables = len(seg.vocab), None
        if features and method != "bos":
            c = with_syllable_features(Corpus(seg.O, seg.vocab, syllables),
                                       [best_path(lat) for lat in lattices])
            seg, syllables = seg._replace(vocab=c.vocab, O=c.O), c.syllables
            test_syllables = tuple(tuple(b) for b in test_best)
        out[method] = Heard(seg, syllables, par, words, time.perf_counter() - start, n_words,
                            test_syllables)
    return out
