"""Concept-aided MCL (the paper's Algorithm 2 with eq. 23): when an utterance is heard, each
particle's weight is multiplied by p(O_t | x_t, Θ) of the learned spatial concepts.

It plugs into :func:`spcoa_jax.localize.mcl.mcl` through the extra-likelihood hook, so MCL
itself knows nothing of words.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from spcoa_jax.concepts.hyper import Theta
from spcoa_jax.concepts.likelihood import log_p_O_given_x
from spcoa_jax.speech.syllables import kana_to_syllables, syllables_to_romaji


class Utterances(NamedTuple):
    """Per-step data of the hook: heard [T] bool, O [T, V] bag of words (zeros when silent)."""

    heard: jnp.ndarray
    O: jnp.ndarray


def bag_of_words(sentence: str, vocab: tuple[str, ...]) -> np.ndarray:
    """O_{t,B} [V] of a recognized sentence (words separated by spaces) over the learned
    vocabulary. Words are matched as written (kana vocabularies from transcripts) or through
    their romaji (vocabularies discovered from lattices); unknown words are not in the robot's
    dictionary and are dropped, as the paper's recognizer with the learned words would."""
    index = {w: j for j, w in enumerate(vocab)}
    O = np.zeros(len(vocab), np.float32)
    for word in sentence.split():
        j = index.get(word)
        if j is None:
            j = index.get(syllables_to_romaji(kana_to_syllables(word)))
        if j is not None:
            O[j] += 1
    return O


def utterances(steps: int, heard_steps, sentences, vocab, word_weights=None) -> Utterances:
    """The hook's data for sentences heard at ``heard_steps`` of a ``steps``-long stream.

    ``word_weights [V]`` scales each word's count as the concepts were learned with it (the
    mutual-information word weighting of ``spcoa learn``).
    """
    O = np.zeros((steps, len(vocab)), np.float32)
    heard = np.zeros(steps, bool)
    for step, sentence in zip(np.asarray(heard_steps), sentences):
        O[step] += bag_of_words(sentence, vocab)
        heard[step] = True
    if word_weights is not None:
        O = O * np.asarray(word_weights, np.float32)[None, :]
    return Utterances(jnp.asarray(heard), jnp.asarray(O))


def concept_log_likelihood(theta: Theta, data_t: Utterances, x):
    """The MCL hook (pass as ``extra`` with ``extra_params=theta``): log p(O_t | x_t, Θ) of eq. 23
    at steps with speech, 0 elsewhere."""
    return jnp.where(data_t.heard, log_p_O_given_x(theta, data_t.O, x[:, :2]), 0.0)
