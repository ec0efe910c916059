"""Phoneme accuracy rate (PAR, §IV-B eq. ser): 1 - (S + D + I) / N over ASJ phonemes.

The word delimiter counts as one more letter, so PAR scores recognition and segmentation
together; a place name is scored against the best of its alternatives.
"""

from __future__ import annotations

import numpy as np

from kernels.edit_distance import levenshtein_batch
from spcoa_jax.speech.syllables import PHONEMES

DELIMITER = "|"
_PHONEME_ID = {p: i for i, p in enumerate(sorted({p for ph in PHONEMES for p in ph} | {DELIMITER}))}


def phoneme_ids(words) -> list[int]:
    """Words (tuples of syllable ids) -> phoneme ids with the delimiter between words."""
    out: list[int] = []
    for k, w in enumerate(words):
        if k:
            out.append(_PHONEME_ID[DELIMITER])
        out.extend(_PHONEME_ID[p] for s in w for p in PHONEMES[s])
    return out


def _pad(seqs):
    n = max(1, max(len(s) for s in seqs))
    out = np.full((len(seqs), n), -1, np.int32)
    for k, s in enumerate(seqs):
        out[k, :len(s)] = s
    return out, np.array([len(s) for s in seqs], np.int32)


def par_batch(references, hypotheses) -> np.ndarray:
    """PAR of each hypothesis against its reference; both are lists of word lists. [B] float."""
    ref = [phoneme_ids(r) for r in references]
    hyp = [phoneme_ids(h) for h in hypotheses]
    a, la = _pad(ref)
    b, lb = _pad(hyp)
    d = np.asarray(levenshtein_batch(a, la, b, lb))
    return 1.0 - d / np.maximum(la, 1)


def name_par(alternatives, word) -> float:
    """PAR of one word against a place name: the best over its alternatives (``kiqchiN,daidokoro``)."""
    return float(par_batch([[a] for a in alternatives], [[word]] * len(alternatives)).max())
