"""Reading an utterance with learned words: its syllables split into the words of a learned
vocabulary, as the paper's recognizer does with the learned word dictionary at test time."""

from __future__ import annotations

import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.lattice import Lattice, best_path
from spcoa_jax.speech.syllables import (
    S,
    kana_to_syllables,
    romaji_to_syllables,
    syllables_to_kana,
    syllables_to_romaji,
)

SYLLABLE_MARK = "#"
"""Prefix of a vocabulary entry that counts a syllable heard anywhere in the utterance
(``#ki``), not a word: the syllable features beside discovered words
(:func:`~spcoa_jax.speech.corpus.with_syllable_features`)."""
UNKNOWN_LOG_P = float(np.log(1e-4))
"""Log-probability of a heard syllable that no learned word covers (it is skipped)."""


EDIT_LOG_P = float(np.log(0.05))
"""Log-probability of one misheard syllable (substituted, inserted or dropped) inside a word."""
EDIT_SHARE = 0.5
"""A spoken command's word may be misheard in up to this share of its syllables (rounded down:
none in a word of one syllable, one in a word of two or three, two in four or five): chosen on
SIGVerseV2's names heard by the simulated recognizer, development keys (docs/log.md)."""


def _edits(word, syllables, start: int, longest: int) -> np.ndarray:
    """[longest + 1] Levenshtein distance of ``word`` to ``syllables[start:start + e]`` for each
    e (inf past the string's end)."""
    m, n = len(word), len(syllables)
    out = np.full(longest + 1, np.inf)
    col = np.arange(m + 1, dtype=np.float64)
    out[0] = col[m]
    for e in range(1, min(longest, n - start) + 1):
        heard = syllables[start + e - 1]
        new = np.empty(m + 1)
        new[0] = e
        for k in range(1, m + 1):
            new[k] = min(col[k] + 1, new[k - 1] + 1, col[k - 1] + (word[k - 1] != heard))
        col = new
        out[e] = col[m]
    return out


def best_split(syllables, word_syllables, counts,
               edit_share: float = 0.0) -> tuple[float, list[tuple[int, int, int]]]:
    """The most probable split of a syllable string into learned words (a unigram over their
    corpus counts; a syllable no word covers is skipped at :data:`UNKNOWN_LOG_P`).

    With ``edit_share`` > 0 a word of m syllables may also be heard with up to
    ⌊m · edit_share⌋ syllables substituted, inserted or dropped, each at :data:`EDIT_LOG_P`:
    a recognizer forced onto the learned dictionary finds the closest word, where the exact
    split (the default, the paper's test-time reading) finds none in a misheard name.

    Returns the split's log-probability and its words as (start, end, word) spans."""
    log_p = np.log(np.maximum(counts, 1e-12) / max(float(np.sum(counts)), 1e-12))
    words = [(j, tuple(w), int(len(w) * edit_share)) for j, w in enumerate(word_syllables)
             if counts[j] > 0 and len(w)]
    exact = {w: j for j, w, edits in words if edits == 0}
    fuzzy = [(j, w, edits) for j, w, edits in words if edits > 0]
    longest = max((len(w) for w in exact), default=1)
    n = len(syllables)
    best = np.full(n + 1, -np.inf)
    best[0] = 0.0
    back: list[tuple[int, int]] = [(0, -1)] * (n + 1)

    def relax(end, value, start, j):
        if value > best[end]:
            best[end], back[end] = value, (start, j)

    for start in range(n):   # best[start] is final once every shorter prefix has relaxed it
        relax(start + 1, best[start] + UNKNOWN_LOG_P, start, -1)
        for end in range(start + 1, min(n, start + longest) + 1):
            j = exact.get(tuple(syllables[start:end]))
            if j is not None:
                relax(end, best[start] + log_p[j], start, j)
        for j, w, edits in fuzzy:
            d = _edits(w, syllables, start, len(w) + edits)
            for e in np.flatnonzero(d <= edits):
                if e > 0:
                    relax(start + e, best[start] + log_p[j] + EDIT_LOG_P * d[e], start, j)
    spans, end = [], n
    while end > 0:
        start, j = back[end]
        if j >= 0:
            spans.append((start, end, j))
        end = start
    return float(best[n]), spans[::-1]


def parse_words(syllables, word_syllables, counts, edit_share: float = 0.0) -> list[int]:
    """The learned words of :func:`best_split`, in order."""
    return [j for _, _, j in best_split(syllables, word_syllables, counts, edit_share)[1]]


def text_syllables(text: str, what: str = "text") -> list[int]:
    """The syllables of a written utterance, kana or the paper's romaji (spaces ignored)."""
    joined = "".join(text.split())
    try:
        return (romaji_to_syllables(joined) if joined.isascii() else kana_to_syllables(joined))
    except SpcoaError as err:
        raise SpcoaError(f"{what} {text!r}: expected kana or romaji ({err})") from None


def _syllables(heard) -> list[int]:
    return best_path(heard) if isinstance(heard, Lattice) else list(heard)


def read_words(heard, vocab, counts=None, edit_share: float = EDIT_SHARE) -> list[int]:
    """The learned words, in order, of a spoken command (a syllable string, or a
    :class:`Lattice` read by its best path): :func:`parse_words` over the words of ``vocab``
    (kana or romaji entries; syllable features are no words) with ``edit_share`` and the words'
    corpus ``counts`` [V] (default: all alike)."""
    spelled = [() if v.startswith(SYLLABLE_MARK) else tuple(text_syllables(v, "vocabulary word"))
               for v in vocab]
    counts = np.ones(len(vocab)) if counts is None else np.asarray(counts, np.float64)
    return parse_words(_syllables(heard), spelled, counts, edit_share)


def word_counts(heard, vocab, counts=None, edit_share: float = EDIT_SHARE) -> np.ndarray:
    """O [V] float32: the bag of :func:`read_words`, and for each syllable feature of ``vocab``
    (``#ki``) how often its syllable was heard."""
    O = np.bincount(read_words(heard, vocab, counts, edit_share), minlength=len(vocab))
    return (O + syllable_feature_counts(_syllables(heard), vocab)).astype(np.float32)


def syllable_feature_counts(syllables, vocab) -> np.ndarray:
    """[V] how often each syllable feature's syllable occurs in ``syllables`` (0 for words)."""
    heard = np.bincount(np.asarray(list(syllables), np.int64), minlength=S)
    return np.array([heard[romaji_to_syllables(v[len(SYLLABLE_MARK):])[0]]
                     if v.startswith(SYLLABLE_MARK) else 0 for v in vocab], np.float32)


def spellings(word: str) -> tuple[str, str]:
    """(kana, romaji) of a vocabulary word written in either."""
    syllables = text_syllables(word, "vocabulary word")
    return syllables_to_kana(syllables), syllables_to_romaji(syllables)


def name_of(log_w, vocab) -> dict:
    """The name a word distribution gives (log p [V] over ``vocab``): its most probable word,
    never a syllable feature, as kana and romaji, with that probability."""
    log_w = np.asarray(log_w, np.float64)
    words = np.array([not v.startswith(SYLLABLE_MARK) for v in vocab])
    j = int(np.argmax(np.where(words, log_w, -np.inf)))
    kana, romaji = spellings(vocab[j])
    return {"kana": kana, "romaji": romaji, "p": float(np.exp(log_w[j]))}
