"""``spcoa learn``: learn spatial concepts from a SpCoDataset folder or the built-in room, with
the transcripts' words or recognized and segmented speech; report ARI and place-name PAR."""

from __future__ import annotations

import argparse
import json
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from kernels.contingency import ari
from spcoa_jax.concepts.dpm import fit_dpm
from spcoa_jax.concepts.fit import SELECTIONS, WORD_MODES, concepts_used, fit, selected_state
from spcoa_jax.concepts.gibbs import SAMPLERS
from spcoa_jax.concepts.hyper import Hyper
from spcoa_jax.concepts.likelihood import best_word
from spcoa_jax.concepts.store import save_theta
from spcoa_jax.speech import segment
from spcoa_jax.speech.par import name_par
from spcoa_jax.speech.recognizer import recognize
from spcoa_jax.speech.segment import METHODS
from spcoa_jax.speech.syllables import kana_to_syllables, romaji_to_syllables, sentence_to_words


def add_arguments(parser: argparse.ArgumentParser) -> None:
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", help="SpCoDataset folder (e.g. .../SIGVerseV2)")
    src.add_argument("--world", choices=["room"], help="built-in simulated world (trial = seed)")
    parser.add_argument("--words", default="transcripts", choices=("transcripts",) + METHODS,
                        help="the sentences' own words, or recognized and segmented speech")
    parser.add_argument("--segment-iterations", type=int, default=100,
                        help="sweeps of the word segmentation (lattice, nbest1)")
    parser.add_argument("--model", default="spcoa", choices=["spcoa", "dpm"])
    parser.add_argument("--chains", type=int, default=64)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--iterations", type=int, default=100)
    parser.add_argument("--anneal", type=int, default=0, help="sweeps of word-likelihood annealing")
    parser.add_argument("--select", default="joint", choices=SELECTIONS)
    parser.add_argument("--sampler", default="blocked", choices=SAMPLERS,
                        help="C_t blocked given W, φ, π (the paper) or collapsed over them")
    parser.add_argument("--word-selection", default="mi", choices=WORD_MODES,
                        help="'mi': weight words by mutual information with place (SpCoA only)")
    parser.add_argument("--top", type=int, default=3, help="top words reported per concept")
    parser.add_argument("--out", help="folder for the first seed's selected Θ")
    parser.add_argument("--json", action="store_true", help="print one JSON line")


class Teaching(NamedTuple):
    """What one seed learns from: x_{T_o}, the sentences, and the answers to score against."""

    x: np.ndarray                 # [N, 2] teaching positions (m)
    sentences: tuple[str, ...]    # hiragana, words separated by spaces
    labels: np.ndarray            # [N] ground-truth concept
    places: np.ndarray            # [N] teaching place (0..P-1)
    names: tuple[tuple[tuple[int, ...], ...], ...]  # per label, its names as syllable tuples


def _dataset_teaching(path) -> Teaching:
    from spcoa_jax.world.spcodataset import load_spcodataset
    data = load_spcodataset(path)
    labels = np.asarray(data.labels)
    places = (np.unique(np.asarray(data.place_codes), return_inverse=True)[1]
              if data.place_codes is not None else labels)
    names = tuple(tuple(tuple(romaji_to_syllables(n)) for n in alts) for alts in data.place_names)
    return Teaching(np.asarray(data.x, np.float32), data.sentences, labels, places, names)


def _world_teaching(seed: int) -> Teaching:
    """Trial ``seed`` of the room, taught at its true poses (the stream's x_true)."""
    from spcoa_jax.world.scenario import make_trial
    trial = make_trial("room", seed)
    x = np.asarray(trial.stream.x_true)[trial.teach_steps, :2]
    labels = np.asarray(trial.labels)
    names: list[list[tuple[int, ...]]] = [[] for _ in range(int(labels.max()) + 1)]
    for place, label in zip(trial.teach_place, labels):
        for n in trial.world.place_names[place]:
            if tuple(romaji_to_syllables(n)) not in names[label]:
                names[label].append(tuple(romaji_to_syllables(n)))
    return Teaching(x.astype(np.float32), trial.sentences, labels,
                    np.asarray(trial.teach_place), tuple(tuple(n) for n in names))


def _bag_of_transcripts(sentences):
    vocab = sorted({w for s in sentences for w in s.split()})
    index = {w: j for j, w in enumerate(vocab)}
    O = np.zeros((len(sentences), len(vocab)), np.float32)
    for t, s in enumerate(sentences):
        for w in s.split():
            O[t, index[w]] += 1.0
    return O, tuple(vocab), [tuple(kana_to_syllables(w)) for w in vocab]


def bag_of_words(key, sentences, words: str, iterations: int = 100):
    """(O [N, V], vocab, the words as syllable tuples) for the sentences as ``words`` hears them:
    ``transcripts`` = the sentences' own words; otherwise the simulated recognizer's lattices
    segmented by latticelm (``lattice``), 1-best NPYLM (``nbest1``) or bag of syllables."""
    if words == "transcripts":
        return _bag_of_transcripts(sentences)
    k_rec, k_seg = jax.random.split(key)
    spoken = [[s for w in sentence_to_words(x) for s in w] for x in sentences]
    lattices = recognize(k_rec, spoken).lattices
    seg = segment(k_seg, lattices, method=words, iterations=iterations)
    return (np.asarray(seg.O, np.float32), tuple(seg.vocab),
            [tuple(romaji_to_syllables(v)) for v in seg.vocab])


def place_name_par(theta, teaching: Teaching, word_syllables) -> list[float]:
    """§IV-D: at each teaching place (the mean of its teaching positions) the best word
    argmax_w p(w | x, Θ), scored by PAR against the place's names (best alternative)."""
    places = np.unique(teaching.places)
    xy = np.stack([teaching.x[teaching.places == p].mean(0) for p in places])
    best = np.asarray(best_word(theta, jnp.asarray(xy)))
    label = [int(np.bincount(teaching.labels[teaching.places == p]).argmax()) for p in places]
    return [name_par(teaching.names[l], word_syllables[w]) for l, w in zip(label, best)]


def _summary(values):
    v = np.asarray(values, np.float64)
    return {"mean": float(v.mean()), "std": float(v.std()), "n": int(v.size)}


def main(args: argparse.Namespace) -> int:
    dataset = _dataset_teaching(args.data) if args.data else None
    hyper = Hyper()
    ari_C, ari_i, used, par, first = [], [], [], [], None
    for seed in range(args.seeds):
        teaching = dataset or _world_teaching(seed)
        k_words, key = jax.random.split(jax.random.key(seed))
        O, vocab, syllables = bag_of_words(k_words, teaching.sentences, args.words,
                                           args.segment_iterations)
        x = jnp.asarray(teaching.x)
        if args.model == "dpm":
            r = fit_dpm(key, O, hyper, chains=args.chains, iterations=args.iterations,
                        select=args.select, sampler=args.sampler)
        else:
            r = fit(key, x, O, hyper, chains=args.chains, iterations=args.iterations,
                    anneal=args.anneal, select=args.select, words=args.word_selection,
                    sampler=args.sampler)
        s = selected_state(r)
        labels, places = jnp.asarray(teaching.labels), jnp.asarray(teaching.places)
        ari_C.append(float(ari(s.C, labels, hyper.L, int(labels.max()) + 1)))
        ari_i.append(float(ari(s.i, places, hyper.K, int(places.max()) + 1)))
        used.append(concepts_used(s.C, hyper.L))
        if args.model == "spcoa":
            par += place_name_par(s.theta, teaching, syllables)
        first = first or (s, r, O, vocab)
    s, r, O, vocab = first
    counts = np.asarray(jax.nn.one_hot(s.C, hyper.L).T @ O)
    top = {int(l): [vocab[j] for j in np.argsort(-np.asarray(s.theta.log_W[l]))[:args.top]]
           for l in np.flatnonzero(counts.sum(1) > 0)}
    result = {"model": args.model, "words": args.words, "chains": args.chains,
              "seeds": args.seeds, "iterations": args.iterations,
              "data": args.data or f"world:{args.world}",
              "word_selection": args.word_selection if args.model == "spcoa" else "all",
              "ARI_C": _summary(ari_C), "ARI_i": _summary(ari_i),
              "concepts_used": _summary(used), "top_words": top}
    if par:
        result["PAR_name"] = _summary(par)
    if args.out:
        save_theta(args.out, s.theta, vocab, hyper,
                   {"word_weights": np.asarray(r.word_weights).tolist(), "model": args.model,
                    "words": args.words})
        result["out"] = str(args.out)
    print(json.dumps(result, ensure_ascii=False))
    return 0
