"""Online learning over seeds (``spcoa learn --online``): each seed's teaching events through
:func:`~spcoa_jax.concepts.online.learn_online` in their order, scored after every step."""

from __future__ import annotations

from typing import Callable

import jax
import numpy as np

from spcoa_jax.concepts.fit import concepts_used
from spcoa_jax.concepts.hyper import Hyper
from spcoa_jax.concepts.online import OnlineSettings, learn_online, poses, posterior_log_W
from spcoa_jax.errors import SpcoaError
from spcoa_jax.experiments.learning import names_from
from spcoa_jax.experiments.teaching import Teaching, ari_against
from spcoa_jax.speech.corpus import TRANSCRIPTS, heard_corpus, simulated_lattices
from spcoa_jax.speech.lattice import best_path
from spcoa_jax.speech.online_segment import OnlineSegmenter
from spcoa_jax.speech.par import par_batch
from spcoa_jax.speech.syllables import sentence_to_words

ONLINE_JSON = "online.json"
"""What ``spcoa learn --online --out DIR`` writes: the command's JSON (``spcoa plot DIR``)."""
SPEECH = (TRANSCRIPTS, "lattice")
"""The words the online learner takes: transcripts, or lattices segmented online (each
utterance when heard, the last ``lag`` re-segmented: :mod:`~spcoa_jax.speech.online_segment`);
segmenting every utterance at once (nbest1, bos over a whole corpus) is not online."""


def _heard(key, teaching: Teaching, speech: str, lattices, settings: OnlineSettings,
           syllable_features: bool):
    """(words for :func:`learn_online`, the vocabulary, the segmenter or None, each utterance's
    syllable features or None)."""
    if speech == TRANSCRIPTS:
        corpus = heard_corpus(key, teaching.sentences, speech, lattices=lattices)
        return corpus.O, corpus.vocab, None, None
    k_rec, k_seg = jax.random.split(key)
    if lattices is None:
        lattices = simulated_lattices(k_rec, teaching.sentences)
    seg = OnlineSegmenter(k_seg, lattices, lag=settings.lag, sweeps=settings.segment_sweeps)
    features = [best_path(lat) for lat in lattices] if syllable_features else None
    return seg.hear, seg.vocab, seg, features


def read_clouds(path, x) -> tuple[np.ndarray, np.ndarray | None]:
    """(points [N, M, D], weights [N, M] or None) from an .npz of ``points`` (each teaching
    event's M poses, metres) and optionally ``weights``: the localizer's particles at the
    teaching times. Refused unless one cloud per teaching position and each cloud's weighted
    mean lies within the positions' extent of them (points in another unit fail that)."""
    try:
        with np.load(path) as f:
            points, weights = f["points"], (f["weights"] if "weights" in f else None)
    except (OSError, ValueError, KeyError) as err:
        raise SpcoaError(f"expected an .npz with 'points' [N, M, D] and optional 'weights' "
                         f"[N, M] ({err})", path=path) from err
    x = np.asarray(x, np.float64)
    try:
        _, log_q, _ = poses(x, (points, weights))
    except SpcoaError as err:
        raise SpcoaError(err.message, path=path, key="points") from err
    mean = np.einsum("nm,nmd->nd", np.exp(log_q), points)
    reach = np.ptp(x, axis=0).max() + 1.0
    if np.any(np.linalg.norm(mean - x, axis=1) > reach):
        t = int(np.argmax(np.linalg.norm(mean - x, axis=1)))
        raise SpcoaError(f"cloud {t}'s mean {mean[t].round(2).tolist()} lies more than the "
                         f"positions' extent ({reach:.1f} m) from its teaching position "
                         f"{x[t].round(2).tolist()}: expected the poses in metres, in the "
                         "positions' frame", path=path, key="points")
    return points, weights


def online_seeds(teaching_of: Callable[[int], Teaching], seeds: int, hyper: Hyper,
                 settings: OnlineSettings, *, seed_offset: int = 0,
                 speech: str = TRANSCRIPTS, lattices=None,
                 syllable_features: bool = True, clouds=None) -> tuple[dict, dict]:
    """Seed s = seed_offset .. seed_offset + seeds − 1 learned online from ``teaching_of(s)``
    (key(s): a seed's numbers depend on s alone), its words ``speech`` hears (of ``lattices``,
    the utterances' real recognition, where given; else the simulated recognizer's; with
    ``syllable_features``, lattice words come with their best path's syllables; with
    ``clouds``, each event's poses instead of its position: :func:`read_clouds`). Returns
    the per-seed scores (``ARI_C``, ``ARI_i`` where the teaching has labels,
    ``PAR_sentence`` of segmented words, ``concepts_used``, ``seconds``) and, for the first
    seed, ``per_step`` (lists a step: ``seconds``, ``concepts``, ``ARI_C`` with labels) and
    ``names``."""
    if speech not in SPEECH:
        raise SpcoaError(f"--online learns from transcribed words or lattices segmented online; "
                         f"{speech!r} words come from segmenting every utterance at once, which "
                         "is not online", key="words")
    scores: dict[str, list] = {"ARI_C": [], "ARI_i": [], "PAR_sentence": [],
                               "concepts_used": [], "seconds": []}
    first = None
    for seed in range(seed_offset, seed_offset + seeds):
        teaching = teaching_of(seed)
        k_words, key = jax.random.split(jax.random.key(seed))
        words, vocab, seg, features = _heard(k_words, teaching, speech, lattices, settings,
                                             syllable_features)
        r = learn_online(key, teaching.x, words, hyper, settings, syllables=features,
                         clouds=clouds)
        if teaching.labels is not None:
            scores["ARI_C"].append(ari_against(r.C, teaching.labels, hyper.L))
            scores["ARI_i"].append(ari_against(r.i, teaching.spots, hyper.K))
        if seg is not None and all(teaching.sentences):  # transcripts to score against
            reference = [sentence_to_words(x) for x in teaching.sentences]
            scores["PAR_sentence"].append(float(par_batch(reference, seg.words).mean()))
        scores["concepts_used"].append(concepts_used(r.C, hyper.L))
        scores["seconds"].append(float(np.sum(r.seconds)))
        if first is None:
            stats = jax.tree.map(lambda a: a[r.best], r.particles.stats)
            beta0 = r.particles.h[r.best, 0]
            V = r.O.shape[1]
            names = names_from(posterior_log_W(stats, beta0, V), r.C, r.O, tuple(vocab),
                               hyper.L)
            # a concept whose every token went to its template has no word of its own to say
            names = {l: v for l, v in names.items() if float(stats.n_lw[l]) > 0}
            first = {"per_step": _per_step(r, teaching, hyper.L), "names": names}
    return scores, first


def _per_step(r, teaching: Teaching, L: int) -> dict:
    out = {"seconds": [float(s) for s in r.seconds],
           "concepts": [int(concepts_used(C, L)) for C in r.C_steps]}
    if teaching.labels is not None:
        # unheard events padded with C = −1 (a zero one-hot row: they count nowhere), so that
        # every step's ARI has one shape and one compilation
        padded = np.full((len(r.C_steps), len(teaching.labels)), -1)
        for t, C in enumerate(r.C_steps):
            padded[t, :len(C)] = C
        out["ARI_C"] = [ari_against(C, teaching.labels, L) for C in padded]
    return out


def step_seconds(per_step: dict, n: int = 10) -> dict:
    """The mean seconds of steps 2 .. n + 1 (the first compiles) and of the last n steps."""
    s = per_step["seconds"]
    return {"first": float(np.mean(s[1:n + 1])), "last": float(np.mean(s[-n:])),
            "total": float(np.sum(s))}
