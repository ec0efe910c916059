"""Spatial concepts learned from teaching data: SpCoA on (x, O) or the words-only DPM on O,
scored against the teaching's answers; over seeds, what ``spcoa learn`` reports."""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from spcoa_jax.concepts.dpm import fit_dpm
from spcoa_jax.concepts.fit import FitResult, concepts_used, fit, selected_state
from spcoa_jax.concepts.gibbs import GibbsState
from spcoa_jax.concepts.hyper import Hyper
from spcoa_jax.experiments.teaching import Teaching, ari_against, place_name_par
from spcoa_jax.speech.corpus import TRANSCRIPTS, Corpus, heard_corpus


def fit_model(key, x, O, hyper: Hyper, model: str = "spcoa", *, chains: int, iterations: int,
              anneal: int = 0, select: str = "joint", words: str = "mi",
              sampler: str = "blocked") -> FitResult:
    """SpCoA (``model="spcoa"``) on positions x [N, 2] and counts O [N, V], or the DPM
    (``"dpm"``) on O alone, which has no ``anneal`` and no word weighting."""
    if model == "dpm":
        return fit_dpm(key, O, hyper, chains=chains, iterations=iterations, select=select,
                       sampler=sampler)
    return fit(key, jnp.asarray(x), O, hyper, chains=chains, iterations=iterations,
               anneal=anneal, select=select, words=words, sampler=sampler)


class SeedLearned(NamedTuple):
    """One seed's selected chain, its fit and the corpus it was fitted to."""

    state: GibbsState
    fit: FitResult
    corpus: Corpus


def learn_seeds(teaching_of: Callable[[int], Teaching], seeds: int, hyper: Hyper, *,
                speech: str = TRANSCRIPTS, segment_iterations: int = 100,
                model: str = "spcoa", **fit_options) -> tuple[dict[str, list], SeedLearned]:
    """Learn seed s = 0 .. seeds−1 from ``teaching_of(s)``, its corpus as ``speech`` hears it
    (:func:`~spcoa_jax.speech.corpus.heard_corpus`) and ``fit_options`` of :func:`fit_model`.

    Returns the per-seed scores (``ARI_C``, ``ARI_i`` where the teaching has labels,
    ``concepts_used``, and for SpCoA ``PAR_name``, one per teaching place of every seed) and
    the first seed's result."""
    scores: dict[str, list] = {"ARI_C": [], "ARI_i": [], "concepts_used": [], "PAR_name": []}
    first = None
    for seed in range(seeds):
        teaching = teaching_of(seed)
        k_words, key = jax.random.split(jax.random.key(seed))
        corpus = heard_corpus(k_words, teaching.sentences, speech, segment_iterations)
        r = fit_model(key, teaching.x, corpus.O, hyper, model, **fit_options)
        s = selected_state(r)
        if teaching.labels is not None:
            scores["ARI_C"].append(ari_against(s.C, teaching.labels, hyper.L))
            scores["ARI_i"].append(ari_against(s.i, teaching.places, hyper.K))
        scores["concepts_used"].append(concepts_used(s.C, hyper.L))
        if model == "spcoa" and teaching.names:
            scores["PAR_name"] += place_name_par(s.theta, teaching, corpus.syllables)
        first = first or SeedLearned(s, r, corpus)
    return scores, first


def top_words(learned: SeedLearned, L: int, top: int) -> dict[int, list[str]]:
    """Per concept that holds a datum, its ``top`` most probable words."""
    s, corpus = learned.state, learned.corpus
    counts = np.asarray(jax.nn.one_hot(s.C, L).T @ corpus.O)
    return {int(l): [corpus.vocab[j] for j in np.argsort(-np.asarray(s.theta.log_W[l]))[:top]]
            for l in np.flatnonzero(counts.sum(1) > 0)}
