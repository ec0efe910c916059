"""Teaching data: what spatial concepts are learned from (x_{T_o} and the sentences) and the
answers they are scored against, built from a dataset or from a generated world; and the PAR
of the name the learned concepts say at each teaching place (§IV-D)."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from spcoa_jax.concepts.likelihood import best_word
from spcoa_jax.metrics import ari
from spcoa_jax.speech.par import name_par
from spcoa_jax.speech.syllables import romaji_to_syllables
from spcoa_jax.world.scenario import Trial
from spcoa_jax.world.spcodataset import SpCoData


class Teaching(NamedTuple):
    """What one seed or trial learns from: x_{T_o}, the sentences, and the answers to score
    against."""

    x: np.ndarray                 # [N, 2] teaching positions (m)
    sentences: tuple[str, ...]    # hiragana, words separated by spaces
    labels: np.ndarray | None     # [N] ground-truth concept (None: nothing to score against)
    places: np.ndarray | None     # [N] teaching place (0..P-1)
    names: tuple[tuple[tuple[int, ...], ...], ...]  # per label, its names as syllable tuples


def label_names(groups) -> tuple:
    """Per label, the distinct names of its group (romaji) as syllable tuples."""
    return tuple(tuple(dict.fromkeys(tuple(romaji_to_syllables(n)) for n in g)) for g in groups)


def dataset_teaching(data: SpCoData) -> Teaching:
    """A dataset's teaching: its own x_{T_o}, and its places (its labels where it has none)."""
    places = data.places if data.places is not None else data.labels
    return Teaching(np.asarray(data.x, np.float32), data.sentences, data.labels, places,
                    label_names(data.place_names))


def world_teaching(trial: Trial) -> Teaching:
    """A generated trial, taught at its true poses (the stream's x_true at the teaching steps)."""
    labels = np.asarray(trial.labels)
    groups: list[list[str]] = [[] for _ in range(int(labels.max()) + 1)]
    for place, label in zip(np.asarray(trial.teach_place), labels):
        groups[label] += trial.world.place_names[place]
    x = np.asarray(trial.stream.x_true)[trial.teach_steps, :2].astype(np.float32)
    return Teaching(x, trial.sentences, labels, np.asarray(trial.teach_place), label_names(groups))


def ari_against(assignment, truth, n: int) -> float:
    """ARI of an assignment into ``n`` clusters (C_t: L, i_t: K) against the true one."""
    return float(ari(assignment, truth, n))


def place_name_par(theta, teaching: Teaching, word_syllables) -> list[float]:
    """§IV-D: at each teaching place (the mean of its teaching positions) the best word
    argmax_w p(w | x, Θ), scored by PAR against the place's names (best alternative)."""
    places = np.unique(teaching.places)
    xy = np.stack([teaching.x[teaching.places == p].mean(0) for p in places])
    best = np.asarray(best_word(theta, jnp.asarray(xy)))
    label = [int(np.bincount(teaching.labels[teaching.places == p]).argmax()) for p in places]
    return [name_par(teaching.names[l], word_syllables[w]) for l, w in zip(label, best)]
