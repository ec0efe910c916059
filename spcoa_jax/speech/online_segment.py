"""Word discovery one utterance at a time: latticelm (``segment.gibbs``) with a fixed lag.

When utterance t is heard, its path and segmentation are drawn given the language model of the
utterances before it; then the last ``lag`` utterances and t are re-drawn ``sweeps`` times
(each removed from the model, drawn given the others, added back), the Pitman-Yor
hyper-parameters are redrawn, and t gets its most probable path and segmentation under the
model (``segment.best_words``): the words a learner hears in t. Nothing older than the lag is
touched, so a step costs the same at every t (the model's own tables grow with the words, as
in batch).

Not batch latticelm's: no annealing of the acoustic scores and no type moves (each changes
every occurrence of a word type, however old). The word types are indexed once from every
lattice's candidate paths (``candidates``); an index only, with no probability of its own:
p(word) is the spelling model's, whichever spellings the table lists, so an utterance's draw
does not depend on the lattices after it.
"""

from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from spcoa_jax.host_rng import host_rng
from spcoa_jax.speech.candidates import candidates
from spcoa_jax.speech.lattice import Lattice
from spcoa_jax.speech.npylm import WordModel
from spcoa_jax.speech.segment import Segmentation, best_words, sample_words, segmentation_of
from spcoa_jax.speech.syllables import syllables_to_romaji

SWEEPS = 10
"""Sweeps over the lag a step (the 30 real albert-B lattices: PAR 0.760 at 2 and 5, 0.772 at 10
and 20; docs/log.md)."""


class OnlineSegmenter:
    """latticelm over a stream of lattices (:meth:`hear` them in order). ``vocab`` grows in
    order of first use: the columns of the counts :meth:`hear` returns."""

    def __init__(self, key, lattices: Sequence[Lattice], *, lag: int = 10, sweeps: int = SWEEPS,
                 amw: float = 1.0, max_word: int = 8, beam: float = 6.0):
        self.rng = host_rng(jax.random.bits(key, (4,), jnp.uint32))
        self.cands, self.types = candidates(list(lattices), max_word, beam)
        self.model = WordModel(self.types)
        self.current: list[list[int]] = [[] for _ in self.cands]
        self.lag, self.sweeps, self.amw = lag, sweeps, amw
        self.heard = 0
        self.words: list[tuple[tuple[int, ...], ...]] = []  # each utterance's words as heard
        self.index: dict[tuple[int, ...], int] = {}
        self.vocab: list[str] = []

    def _redraw(self, u: int, decode: bool = False) -> None:
        c = self.cands[u]
        if c.viterbi.size == 1:
            return
        if self.current[u]:
            self.model.remove(self.rng, c.wtype[self.current[u]].tolist())
        self.current[u] = (best_words(self.model, c, self.amw) if decode else
                           sample_words(self.rng, self.model, c, 1.0, self.amw))
        self.model.add(self.rng, c.wtype[self.current[u]].tolist())

    def _spelled(self, u: int) -> tuple[tuple[int, ...], ...]:
        c = self.cands[u]
        return tuple(tuple(int(s) for s in self.types[c.wtype[k]] if s >= 0)
                     for k in self.current[u])

    def hear(self, t: int) -> np.ndarray:
        """Utterance t (the next one) segmented; its word counts over ``vocab`` (which its new
        words extend)."""
        if t != self.heard or t >= len(self.cands):
            raise ValueError(f"utterance {t} heard out of order (next: {self.heard} of "
                             f"{len(self.cands)})")
        self._redraw(t)
        window = range(max(0, t - self.lag), t + 1)
        for _ in range(self.sweeps):
            for u in self.rng.permutation(window):
                self._redraw(int(u))
        self.model.resample(self.rng)
        self._redraw(t, decode=True)
        self.heard += 1
        words = self._spelled(t)
        self.words.append(words)
        for w in words:
            if w not in self.index:
                self.index[w] = len(self.vocab)
                self.vocab.append(syllables_to_romaji(w))
        return np.bincount([self.index[w] for w in words], minlength=len(self.vocab))

    def final_words(self) -> list[tuple[tuple[int, ...], ...]]:
        """Each heard utterance's words under the model now (the last lag re-segmented since
        they were heard; for PAR against the batch segmenter's)."""
        return [self._spelled(u) for u in range(self.heard)]


def segment_online(key, lattices: Sequence[Lattice], *, lag: int = 10,
                   sweeps: int = SWEEPS) -> Segmentation:
    """Every utterance heard in turn (:meth:`OnlineSegmenter.hear`): its words as heard. The
    vocabulary is in order of first use, so utterance t's words are among the first words
    known after it (``known_words``), as a learner beside the segmenter saw them."""
    seg = OnlineSegmenter(key, lattices, lag=lag, sweeps=sweeps)
    for t in range(len(seg.cands)):
        seg.hear(t)
    return segmentation_of(seg.words)


def known_words(O) -> np.ndarray:
    """[N] how many words (columns of O, in order of first use) are known after each utterance."""
    used = np.asarray(O) > 0
    last = np.where(used.any(1), used.shape[1] - 1 - np.argmax(used[:, ::-1], axis=1), -1)
    return np.maximum.accumulate(last) + 1
