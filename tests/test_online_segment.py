"""The online segmenter: a fixed lag (an utterance's words never change once it is older than
the lag), its counts over a vocabulary that grows in order of first use, utterances heard in
order only, and on the authors' real Julius lattices words as good as batch latticelm's."""

import jax
import numpy as np
import pytest

from spcoa_jax.speech.lattice_folder import read_lattice_folder
from spcoa_jax.speech.online_segment import OnlineSegmenter
from spcoa_jax.speech.par import par_batch
from spcoa_jax.speech.segment import segment
from spcoa_jax.speech.syllables import sentence_to_words, syllables_to_romaji


@pytest.fixture(scope="module")
def step30(step30_path):
    lattices = read_lattice_folder(step30_path / "fst_gmm").lattices
    text = (step30_path / "reference.txt").read_bytes().decode("shift_jis").splitlines()
    return lattices, [sentence_to_words(s) for s in text]


def test_words_older_than_the_lag_never_change(step30):
    """After utterance t, every utterance older than t − lag keeps the words it had; the rows
    count each utterance's heard words over the vocabulary in order of first use."""
    lattices, _ = step30
    lag = 3
    seg = OnlineSegmenter(jax.random.key(0), lattices[:12], lag=lag, sweeps=2)
    snapshots, rows = [], []
    for t in range(12):
        rows.append(seg.hear(t))
        snapshots.append(seg.final_words())
    first_use = list(dict.fromkeys(w for words in seg.words for w in words))
    assert seg.vocab == [syllables_to_romaji(w) for w in first_use]
    for row, words in zip(rows, seg.words):  # each row counts its utterance's words
        assert list(row) == [words.count(w) for w in first_use[:len(row)]]
    for t, words in enumerate(snapshots):
        for later in snapshots[t:]:
            assert later[:max(0, t - lag)] == words[:max(0, t - lag)]
    assert any(a != b for a, b in zip(snapshots[-1], seg.words))  # the lag was re-segmented
    with pytest.raises(ValueError, match="out of order"):
        seg.hear(3)


def test_real_lattices_are_segmented_online_as_well_as_in_batch(step30):
    """albert-B's 30 real lattices: the words each utterance is heard as online (10 seeds)
    reach batch latticelm's sentence PAR (100 sweeps, type moves; 4 seeds) within 0.03 — the
    online words are those of one pass, the batch ones of 100 (measured: 0.772 against 0.77 to
    0.78, docs/log.md)."""
    lattices, reference = step30
    online = [par_batch(reference, _heard(OnlineSegmenter(jax.random.key(s), lattices)))
              .mean() for s in range(10)]
    batch = [par_batch(reference, segment(jax.random.key(s), lattices, "lattice", 100).words)
             .mean() for s in range(4)]
    assert np.mean(online) > np.mean(batch) - 0.03 and np.mean(online) > 0.7


def _heard(seg):
    for t in range(len(seg.cands)):
        seg.hear(t)
    return seg.words
