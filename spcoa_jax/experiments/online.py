"""Online learning over seeds (``spcoa learn --online``): each seed's teaching events through
:func:`~spcoa_jax.concepts.online.learn_online` in their order, scored after every step."""

from __future__ import annotations

from typing import Callable

import jax
import numpy as np

from spcoa_jax.concepts.fit import concepts_used
from spcoa_jax.concepts.hyper import Hyper
from spcoa_jax.concepts.online import OnlineSettings, learn_online, posterior_log_W
from spcoa_jax.errors import SpcoaError
from spcoa_jax.experiments.learning import names_from
from spcoa_jax.experiments.teaching import Teaching, ari_against
from spcoa_jax.speech.corpus import TRANSCRIPTS, heard_corpus

ONLINE_JSON = "online.json"
"""What ``spcoa learn --online --out DIR`` writes: the command's JSON (``spcoa plot DIR``)."""
SPEECH = (TRANSCRIPTS,)
"""The words the online learner takes: an utterance's words must be known when it is heard
(segmenting lattices online, given the words so far, is not built: docs/log.md)."""


def online_seeds(teaching_of: Callable[[int], Teaching], seeds: int, hyper: Hyper,
                 settings: OnlineSettings, *, seed_offset: int = 0,
                 speech: str = TRANSCRIPTS) -> tuple[dict, dict]:
    """Seed s = seed_offset .. seed_offset + seeds − 1 learned online from ``teaching_of(s)``
    (key(s): a seed's numbers depend on s alone). Returns the per-seed scores (``ARI_C``,
    ``ARI_i`` where the teaching has labels, ``concepts_used``, ``seconds``) and, for the first
    seed, ``per_step`` (lists a step: ``seconds``, ``concepts``, ``ARI_C`` with labels) and
    ``names``."""
    if speech not in SPEECH:
        raise SpcoaError(f"--online learns from transcribed words; {speech!r} words come from "
                         "segmenting every utterance at once, which is not online", key="words")
    scores: dict[str, list] = {"ARI_C": [], "ARI_i": [], "concepts_used": [], "seconds": []}
    first = None
    for seed in range(seed_offset, seed_offset + seeds):
        teaching = teaching_of(seed)
        k_words, key = jax.random.split(jax.random.key(seed))
        corpus = heard_corpus(k_words, teaching.sentences, speech)
        r = learn_online(key, teaching.x, corpus.O, hyper, settings)
        if teaching.labels is not None:
            scores["ARI_C"].append(ari_against(r.C, teaching.labels, hyper.L))
            scores["ARI_i"].append(ari_against(r.i, teaching.spots, hyper.K))
        scores["concepts_used"].append(concepts_used(r.C, hyper.L))
        scores["seconds"].append(float(np.sum(r.seconds)))
        if first is None:
            stats = jax.tree.map(lambda a: a[r.best], r.particles.stats)
            beta0 = r.particles.h[r.best, 0]
            names = names_from(posterior_log_W(stats, beta0), r.C, corpus.O, corpus.vocab,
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
