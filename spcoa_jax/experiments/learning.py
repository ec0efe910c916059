"""Spatial concepts learned from teaching data: SpCoA on (x, O) or the words-only DPM on O,
scored against the teaching's answers; over seeds, what ``spcoa learn`` reports."""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from spcoa_jax.concepts.diagnostics import coclustering_agreement, selection_gap, split_rhat
from spcoa_jax.concepts.dpm import dpm_spec
from spcoa_jax.concepts.fit import FitResult, ModelSpec, concepts_used, fit, selected_state
from spcoa_jax.concepts.gibbs import GibbsState, concepts_holding
from spcoa_jax.concepts.hyper import Hyper
from spcoa_jax.concepts.hyperprior import BETA_BG_GRID, FIXED, HyperPrior
from spcoa_jax.experiments.teaching import Teaching, ari_against, place_name_par
from spcoa_jax.speech.corpus import TRANSCRIPTS, Corpus, heard_corpus
from spcoa_jax.speech.reading import name_of


def model_spec(model: str, hyper: Hyper = Hyper(), *, words: str = ModelSpec().words,
               sampler: str = ModelSpec().sampler, hyper_prior: bool = True,
               split_merge: int = 0, switch_start: str = ModelSpec().switch_start) -> ModelSpec:
    """The :class:`~spcoa_jax.concepts.fit.ModelSpec` a model name fits with. ``"spcoa"``: the
    engine's model (``words``, ``sampler`` and, with ``hyper_prior``, β0 and V0 drawn from
    their hyper-priors, β_bg too under ``words="templates"``; β0 stays fixed under the
    fractional counts of ``words="mi"``); with the defaults, ``ModelSpec(hyper)``.
    ``"spcoa_paper"``: the paper's model as printed, every word a concept word, its
    hyper-parameters (``Hyper()``'s, at ``hyper``'s L and K), the blocked sampler. ``"dpm"``:
    the words-only baseline with the same word model and priors as ``"spcoa"``
    (:func:`~spcoa_jax.concepts.dpm.dpm_spec`). ``split_merge``: proposals a sweep of whole
    concepts, ``switch_start``: where the switches start (neither in ``"spcoa_paper"``: the
    paper's sampler)."""
    prior = HyperPrior() if hyper_prior else FIXED
    if words == "templates" and hyper_prior:
        prior = prior._replace(beta_bg=BETA_BG_GRID)
    if words == "mi":
        prior = prior._replace(beta0=None)
    if model == "spcoa_paper":
        return ModelSpec(Hyper(L=hyper.L, K=hyper.K), "all", "blocked", FIXED,
                         switch_start="coin")   # unread: the paper's model has no switches
    spec = ModelSpec(hyper, words, sampler, prior, True, split_merge, switch_start)
    return dpm_spec(spec) if model == "dpm" else spec


class SeedLearned(NamedTuple):
    """One seed's selected chain, its fit and the corpus it was fitted to."""

    state: GibbsState
    fit: FitResult
    corpus: Corpus


DIAGNOSTICS = ("log_joint", "selection_gap", "log_joint_spread", "agreement_selected",
               "agreement_pairwise", "concepts_spread", "rhat_log_joint", "rhat_concepts",
               "shared_top_words")
"""Per seed, label-invariant diagnostics of the chains (``spcoa learn`` reports their mean)."""


def chain_diagnostics(r: FitResult) -> dict[str, float]:
    """The selected chain's log joint and its lead over the best other chain, the sd of the
    chains' log joints, the mean ARI of
    the selected chain's concepts against the other chains' and among all chains, the sd of
    the number of concepts over chains (all the same where the chains found one mode), and the
    rank-normalised split-R̂ of the log joint and of the number of concepts over the second half
    of the sweeps (NaN without a trace of at least 8 sweeps or with one chain; inf where chains
    stay at different constant values), and :func:`shared_top_words` of the selected chain."""
    C = np.asarray(r.state.C)
    L = r.state.theta.log_pi.shape[-1]
    agreement = coclustering_agreement(C, r.selected, L)
    used = np.asarray(concepts_holding(jnp.asarray(C), L))  # per chain
    return {"log_joint": float(r.log_joint[r.selected]),
            "selection_gap": selection_gap(r.log_joint, r.selected),
            "log_joint_spread": float(np.std(np.asarray(r.log_joint, np.float64))),
            "agreement_selected": float(agreement.selected),
            "agreement_pairwise": float(agreement.pairwise),
            "concepts_spread": float(np.std(used)),
            "rhat_log_joint": _rhat(None if r.trace is None else r.trace.log_joint),
            "rhat_concepts": _rhat(None if r.trace is None else r.trace.concepts),
            "shared_top_words": shared_top_words(r.state.theta.log_W[r.selected],
                                                 r.state.C[r.selected], L)}


def _rhat(trace) -> float:
    """Split-R̂ (rank-normalised) of the second half of a trace [chains, iterations]."""
    if trace is None or trace.shape[0] < 2 or trace.shape[1] < 8:
        return float("nan")
    return split_rhat(np.asarray(trace)[:, trace.shape[1] // 2:], rank=True)


def learn_seeds(teaching_of: Callable[[int], Teaching], seeds: int, spec: ModelSpec, *,
                seed_offset: int = 0, speech: str = TRANSCRIPTS, segment_iterations: int = 100,
                lattices=None, syllable_features: bool = False,
                **fit_options) -> tuple[dict[str, list], SeedLearned]:
    """Learn seed s = seed_offset .. seed_offset + seeds − 1 from ``teaching_of(s)``, its corpus
    as ``speech`` hears it (:func:`~spcoa_jax.speech.corpus.heard_corpus`; from the utterances'
    own ``lattices`` where given, with ``syllable_features`` beside discovered words) and
    ``fit_options`` of :func:`~spcoa_jax.concepts.fit.fit`; a seed's numbers depend on s alone.

    Returns the per-seed scores (``ARI_C``, ``ARI_i`` where the teaching has labels,
    ``concepts_used``, and for a model with positions ``PAR_name``, one per teaching spot of
    every seed) and the first seed's result."""
    scores: dict[str, list] = {"ARI_C": [], "ARI_i": [], "concepts_used": [], "PAR_name": [],
                               **{k: [] for k in DIAGNOSTICS}}
    L, K = spec.hyper.L, spec.hyper.K
    first = None
    for seed in range(seed_offset, seed_offset + seeds):
        teaching = teaching_of(seed)
        k_words, key = jax.random.split(jax.random.key(seed))
        corpus = heard_corpus(k_words, teaching.sentences, speech, segment_iterations, lattices,
                              syllable_features)
        r = fit(key, teaching.x, corpus.O, spec, **fit_options)
        s = selected_state(r)
        if teaching.labels is not None:
            scores["ARI_C"].append(ari_against(s.C, teaching.labels, L))
            if spec.positions:  # the DPM has one position distribution: no i_t to score
                scores["ARI_i"].append(ari_against(s.i, teaching.spots, K))
        scores["concepts_used"].append(concepts_used(s.C, L))
        for k, v in chain_diagnostics(r).items():
            scores[k].append(v)
        if spec.positions and teaching.names:
            scores["PAR_name"] += place_name_par(words_only(s.theta, corpus.n_words), teaching,
                                                 corpus.syllables)
        first = first or SeedLearned(s, r, corpus)
    return scores, first


def shared_top_words(log_W, C, L: int) -> float:
    """Share of the concepts holding a datum whose most probable word is also the most probable
    word of at least half of those concepts: near 1 when the concepts are sentence templates
    ("ここ", "です" on top everywhere), near 0 when each concept has a name of its own."""
    used = np.flatnonzero(np.bincount(np.asarray(C), minlength=L) > 0)
    if used.size < 2:
        return 0.0
    top = np.argmax(np.asarray(log_W)[used], axis=1)
    return float(np.mean(np.bincount(top)[top] >= used.size / 2))


def learning_warnings(scores: dict) -> list[str]:
    """What a user should act on, from the seeds' diagnostics (``learn_seeds``' scores)."""
    out = []
    if np.mean(scores["shared_top_words"]) >= 0.5:
        out.append("the concepts look like sentence templates: most share their top word "
                   "(try --word-model templates, or check the positions' spread)")
    gap, spread = np.nanmean(scores["selection_gap"]), np.nanmean(scores["log_joint_spread"])
    if np.isfinite(gap) and gap < spread:
        out.append(f"the selected chain leads the next by {gap:.1f} nats, less than the chains' "
                   f"log joints spread ({spread:.1f}): more chains or sweeps may change the answer")
    return out


def words_only(theta, n: int):
    """Θ with its word distributions cut to the first ``n`` columns, the words (no syllable
    features): what a name is chosen from (not renormalised: only their order is read)."""
    return theta._replace(log_W=theta.log_W[..., :n],
                          log_W0=None if theta.log_W0 is None else theta.log_W0[..., :n])


def concept_names(learned: SeedLearned, L: int) -> dict[int, dict]:
    """:func:`names_of` the seed's selected chain."""
    c = learned.corpus
    return names_of(learned.state.theta, learned.state.C, c.O, c.vocab, L)


def names_of(theta, C, O, vocab, L: int) -> dict[int, dict]:
    """Per concept that holds a datum with words, its name: the word of highest p(w | C = l, Θ)
    (under the switch models, of the concept words' W_l; never a syllable feature), as kana and
    romaji, with that probability (:func:`~spcoa_jax.speech.reading.name_of`)."""
    return names_from(theta.log_W, C, O, vocab, L)


def names_from(log_W, C, O, vocab, L: int) -> dict[int, dict]:
    """:func:`names_of` from the concepts' word distributions log_W [L, V] themselves."""
    log_W = np.asarray(log_W)
    return {int(l): name_of(log_W[l], vocab) for l in _concepts_heard(C, O, L)}


def top_words(learned: SeedLearned, L: int, top: int) -> dict[int, list[str]]:
    """Per concept that holds a datum with words, its ``top`` most probable words."""
    log_W = np.asarray(words_only(learned.state.theta, learned.corpus.n_words).log_W)
    vocab = learned.corpus.vocab
    return {int(l): [vocab[j] for j in np.argsort(-log_W[l])[:top]]
            for l in _concepts_heard(learned.state.C, learned.corpus.O, L)}


def _concepts_heard(C, O, L: int) -> np.ndarray:
    """The concepts that hold a datum with at least one word."""
    counts = np.asarray(jax.nn.one_hot(jnp.asarray(C), L).T @ jnp.asarray(O, jnp.float32))
    return np.flatnonzero(counts.sum(1) > 0)
