"""Word discovery over seeds, scored by PAR against reference transcripts and place names:
what ``spcoa segment`` runs. Seed s segments with ``fold_in(key(0), s)``, so a seed's words do
not depend on the seeds run beside it."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, NamedTuple

import jax
import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.par import par_batch
from spcoa_jax.speech.recognizer import channel, recognize
from spcoa_jax.speech.segment import TYPE_MOVES, segment
from spcoa_jax.speech.syllables import romaji_to_syllables, sentence_to_words, syllables_to_romaji
from spcoa_jax.speech.textio import write_text_atomic
from spcoa_jax.world.tables import numbered_lines

NAME_FOUND = 0.8
"""A name counts as discovered when some word is within this PAR of it."""


class Spoken(NamedTuple):
    """What word discovery runs on and is scored against."""

    reference: list | None    # per utterance, its words as syllable tuples (None: unscored)
    names: list | None        # per place, its name alternatives as syllable tuples
    lattices: list | None     # the utterances' lattices (None: the reference is recognized)


def place_names(groups, where=None) -> list:
    """Romaji name alternatives → syllable tuples, one group per place (repeated groups and
    empty ones dropped)."""
    return [tuple(tuple(romaji_to_syllables(a, path=where)) for a in g)
            for g in dict.fromkeys(map(tuple, groups)) if g]


def taught(sentences, name_groups, where=None) -> Spoken:
    """Teaching sentences (spaced kana) and their places' names, to be recognized."""
    return Spoken([sentence_to_words(s, path=where) for s in sentences],
                  place_names(name_groups, where), None)


def recognized(lattices, reference: Path | None = None, encoding: str | None = None) -> Spoken:
    """Lattices of real recognition, scored against ``reference`` (one transcript a line,
    words spaced; blank lines skipped) when given."""
    if reference is None:
        return Spoken(None, None, lattices)
    words = [sentence_to_words(l, path=reference, line=n)
             for n, l in numbered_lines(Path(reference), encoding)]
    if len(words) != len(lattices):
        raise SpcoaError(f"{len(words)} transcripts for {len(lattices)} lattices", path=reference)
    return Spoken(words, None, lattices)


def name_scores(names, words) -> np.ndarray:
    """Per name (a tuple of alternatives), the PAR of the discovered word closest to it."""
    vocab = sorted({w for ws in words for w in ws}) or [()]
    pairs = [(k, a, w) for k, alts in enumerate(names) for a in alts for w in vocab]
    par = par_batch([[a] for _, a, _ in pairs], [[w] for _, _, w in pairs])
    best = np.full(len(names), -np.inf)
    np.maximum.at(best, [k for k, _, _ in pairs], par)
    return best


def spoken_syllables(spoken: Spoken) -> list | None:
    """Each utterance's reference as one syllable string (None without a reference)."""
    if spoken.reference is None:
        return None
    return [[s for w in ws for s in w] for ws in spoken.reference]


def seed_keys(seed: int):
    """(recognizer key, segmenter key) of seed s: ``fold_in(key(0), s)`` split in two."""
    return jax.random.split(jax.random.fold_in(jax.random.key(0), seed))


def heard(key, spoken: Spoken, noise: float = 1.0) -> list:
    """The lattices word discovery runs on: the spoken corpus's own, or its reference recognized
    with ``channel(noise)``."""
    if spoken.lattices is not None:
        return spoken.lattices
    return recognize(key, spoken_syllables(spoken), channel(noise)).lattices


def discover(spoken_of: Callable[[int], Spoken], method: str = "lattice", seeds: int = 1, *,
             seed_offset: int = 0, iterations: int = 100, type_moves: int = TYPE_MOVES,
             noise: float = 1.0, out: Path | None = None) -> tuple[dict[str, list], int | None]:
    """Segment ``spoken_of(s)`` for each seed s from ``seed_offset`` (recognized with
    ``channel(noise)`` where it has no lattices); ``out``: write each seed's words, one
    utterance a line in romaji, to ``out/seed_S.txt``.

    Returns the per-seed scores that apply (``PAR_sentence`` with a reference, ``PAR_name``
    and ``names_found`` with names, ``words_per_utterance``) and the number of distinct names
    (None without names)."""
    per_seed: dict[str, list] = {"PAR_sentence": [], "PAR_name": [], "names_found": [],
                                 "words_per_utterance": []}
    n_names = None
    for seed in range(seed_offset, seed_offset + seeds):
        k_rec, k_seg = seed_keys(seed)
        spoken = spoken_of(seed)
        lattices = heard(k_rec, spoken, noise)
        options = {"type_moves": type_moves} if method != "bos" else {}
        seg = segment(k_seg, lattices, method=method, iterations=iterations, **options)
        per_seed["words_per_utterance"].append(float(np.mean([len(ws) for ws in seg.words])))
        if spoken.reference is not None:
            per_seed["PAR_sentence"].append(float(par_batch(spoken.reference, seg.words).mean()))
        if spoken.names:
            per_seed["PAR_name"].append(float(np.mean(name_scores(spoken.names, seg.words))))
            distinct = list(dict.fromkeys((a,) for alts in spoken.names for a in alts))
            found = name_scores(distinct, seg.words) >= NAME_FOUND
            per_seed["names_found"].append(int(found.sum()))
            n_names = len(distinct)
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            text = "".join(" ".join(syllables_to_romaji(w) for w in ws) + "\n" for ws in seg.words)
            write_text_atomic(out / f"seed_{seed}.txt", text)
    return {k: v for k, v in per_seed.items() if v}, n_names
