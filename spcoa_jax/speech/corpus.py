"""The words a learner hears in its teaching sentences, as the counts O_{t,B} that spatial
concepts are learned from: the sentences' own words (transcripts), or their recognition (a real
recognizer's lattices, or the simulated recognizer's) segmented by one of
:data:`~spcoa_jax.speech.segment.METHODS`."""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.lattice import best_path
from spcoa_jax.speech.reading import SYLLABLE_MARK, syllable_feature_counts
from spcoa_jax.speech.recognizer import recognize
from spcoa_jax.speech.segment import segment
from spcoa_jax.speech.syllables import (
    kana_to_syllables,
    romaji_to_syllables,
    sentence_to_words,
    syllables_to_romaji,
)

TRANSCRIPTS = "transcripts"
"""The corpus of the sentences' own words (no recognition)."""


class Corpus(NamedTuple):
    """O_{t,B} and what its columns mean: the first ``words`` columns are words, any after them
    syllable features (:data:`SYLLABLE_MARK`)."""

    O: np.ndarray                     # [N, V] float32 counts per sentence
    vocab: tuple[str, ...]            # each column's word as written (kana or romaji)
    syllables: list                   # each column's word (or feature) as a syllable tuple
    words: int | None = None          # how many columns are words (None: all)

    @property
    def n_words(self) -> int:
        return len(self.vocab) if self.words is None else self.words


def with_syllable_features(corpus: Corpus, heard) -> Corpus:
    """``corpus`` with a column per syllable heard (``heard``: each utterance's syllables)
    counting it in each utterance: evidence that a name's variant segmentations share, where a
    Dirichlet over word types sees unrelated words (``geNkaN|wa`` against ``geN|kaNwa``)."""
    seen = sorted({s for u in heard for s in u})
    features = tuple(SYLLABLE_MARK + syllables_to_romaji((s,)) for s in seen)
    F = np.stack([syllable_feature_counts(u, features) for u in heard]).reshape(len(heard), -1)
    return Corpus(np.concatenate([np.asarray(corpus.O, np.float32), F], 1),
                  corpus.vocab + features, list(corpus.syllables) + [(s,) for s in seen],
                  corpus.n_words)


def transcript_corpus(sentences) -> Corpus:
    """The sentences' own words (spaced kana), vocabulary in sorted order."""
    vocab = sorted({w for s in sentences for w in s.split()})
    index = {w: j for j, w in enumerate(vocab)}
    O = np.zeros((len(sentences), len(vocab)), np.float32)
    for t, s in enumerate(sentences):
        for w in s.split():
            O[t, index[w]] += 1.0
    return Corpus(O, tuple(vocab), [tuple(kana_to_syllables(w)) for w in vocab])


def simulated_lattices(key, sentences) -> list:
    """The default simulated recognizer's lattices of the sentences (spaced kana)."""
    spoken = [[s for w in sentence_to_words(x) for s in w] for x in sentences]
    return recognize(key, spoken).lattices


def heard_corpus(key, sentences, words: str = TRANSCRIPTS, iterations: int = 100,
                 lattices=None, syllable_features: bool = False) -> Corpus:
    """The sentences as ``words`` hears them: :data:`TRANSCRIPTS`, or lattices segmented by
    latticelm (``lattice``), 1-best NPYLM (``nbest1``) or bag of syllables (``bos``) with
    ``iterations`` sweeps: the utterances' own ``lattices`` (a real recognizer's, one per
    sentence) where given, else the default simulated recognizer's of the sentences. With
    ``syllable_features`` the discovered words (``lattice``, ``nbest1``) come with the
    syllables of each lattice's best path (:func:`with_syllable_features`)."""
    if words == TRANSCRIPTS:
        if lattices is not None:
            raise SpcoaError("lattices are segmented into words: choose --words lattice, nbest1 "
                             "or bos, not transcripts", key="words")
        return transcript_corpus(sentences)
    k_rec, k_seg = jax.random.split(key)
    if lattices is None:
        lattices = simulated_lattices(k_rec, sentences)
    seg = segment(k_seg, lattices, method=words, iterations=iterations)
    corpus = Corpus(np.asarray(seg.O, np.float32), tuple(seg.vocab),
                    [tuple(romaji_to_syllables(v)) for v in seg.vocab])
    if syllable_features and words != "bos":
        corpus = with_syllable_features(corpus, [best_path(lat) for lat in lattices])
    return corpus
