"""Teaching data: what spatial concepts are learned from (x_{T_o} and the sentences) and the
answers they are scored against, built from a dataset or from a generated world; and the PAR
of the name the learned concepts say at each teaching spot (§IV-D)."""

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
    spots: np.ndarray | None      # [N] the places scored against: coincident ones merged


def coincident_places(x, places) -> np.ndarray:
    """[N] the spot of each teaching: teaching places whose positions coincide are one spot,
    numbered by the smallest place in it (so ``spots == places`` where nothing coincides).

    Places p and q coincide when their mean teaching positions are no farther apart than the
    larger of their spreads σ = √(tr Σ / 2), the per-axis standard deviation of a place's
    teaching positions about their mean; spots are the connected sets of that relation. Why
    one σ: an equal mixture of two Gaussians of standard deviation σ has a single mode while
    their means are under 2σ apart, so places under 1σ apart are one bump that no position
    distribution can split, only a second name can; a spread-relative bound scales with the
    building where a fixed distance would not. Positions and places only, never a learned
    model."""
    x, places = np.asarray(x, np.float64), np.asarray(places)
    ids, index = np.unique(places, return_inverse=True)
    member = np.eye(len(ids))[index]                                   # [N, P]
    n = member.sum(0)
    mu = member.T @ x / n[:, None]                                     # [P, 2]
    sigma = np.sqrt(np.sum(member * np.sum((x[:, None] - mu) ** 2, -1), 0) / (2 * n))
    gap = np.linalg.norm(mu[:, None] - mu[None], axis=-1)
    linked = gap <= np.maximum(sigma[:, None], sigma[None])
    while True:  # transitive closure by squaring: ⌈log2 P⌉ products at most
        closed = (linked.astype(np.int64) @ linked) > 0
        if (closed == linked).all():
            break
        linked = closed
    first = np.argmax(linked, axis=1)                                  # smallest linked place
    return ids[first][index].astype(places.dtype)


def _with_spots(teaching: Teaching) -> Teaching:
    """The teaching with its spots (:func:`coincident_places`) where it has places."""
    spots = None if teaching.places is None else coincident_places(teaching.x, teaching.places)
    return teaching._replace(spots=spots)


def label_names(groups) -> tuple:
    """Per label, the distinct names of its group (romaji) as syllable tuples."""
    return tuple(tuple(dict.fromkeys(tuple(romaji_to_syllables(n)) for n in g)) for g in groups)


def dataset_teaching(data: SpCoData) -> Teaching:
    """A dataset's teaching: its own x_{T_o}, and its places (its labels where it has none)."""
    places = data.places if data.places is not None else data.labels
    return _with_spots(Teaching(np.asarray(data.x, np.float32), data.sentences, data.labels,
                                places, label_names(data.place_names), None))


def world_teaching(trial: Trial) -> Teaching:
    """A generated trial, taught at its true poses (the stream's x_true at the teaching steps)."""
    labels = np.asarray(trial.labels)
    groups: list[list[str]] = [[] for _ in range(int(labels.max()) + 1)]
    for place, label in zip(np.asarray(trial.teach_place), labels):
        groups[label] += trial.world.place_names[place]
    x = np.asarray(trial.stream.x_true)[trial.teach_steps, :2].astype(np.float32)
    return _with_spots(Teaching(x, trial.sentences, labels, np.asarray(trial.teach_place),
                                label_names(groups), None))


def ari_against(assignment, truth, n: int) -> float:
    """ARI of an assignment into ``n`` clusters (C_t: L, i_t: K) against the true one."""
    return float(ari(assignment, truth, n))


def spot_names(teaching: Teaching) -> list[tuple[tuple[int, ...], ...]]:
    """Per spot (ascending), the names of every place merged into it: each place's names are
    those of its most frequent label."""
    names: dict[int, dict] = {}
    for p in np.unique(teaching.places):
        at = teaching.places == p
        label = int(np.bincount(teaching.labels[at]).argmax())
        spot = int(teaching.spots[at][0])
        names.setdefault(spot, {}).update(dict.fromkeys(teaching.names[label]))
    return [tuple(names[s]) for s in sorted(names)]


def place_name_par(theta, teaching: Teaching, word_syllables) -> list[float]:
    """§IV-D: at each teaching spot (the mean of its teaching positions) the best word
    argmax_w p(w | x, Θ), scored by PAR against the names of the places merged into the spot
    (best alternative), so a spot taught under two names counts once, and either name is right.
    A spot taught with no name has nothing to score and is left out."""
    spots = np.unique(teaching.spots)
    xy = np.stack([teaching.x[teaching.spots == s].mean(0) for s in spots])
    best = np.asarray(best_word(theta, jnp.asarray(xy)))
    return [name_par(names, word_syllables[w])
            for names, w in zip(spot_names(teaching), best) if names]
