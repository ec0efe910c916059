"""``spcoa segment``: word discovery on a corpus, scored by PAR, segmentations written out."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.openfst import read_lattice_dir
from spcoa_jax.speech.par import par_batch
from spcoa_jax.speech.recognizer import channel, recognize
from spcoa_jax.speech.segment import METHODS, segment
from spcoa_jax.speech.syllables import romaji_to_syllables, sentence_to_words, syllables_to_romaji
from spcoa_jax.speech.textio import read_lines, write_text_atomic

NAME_FOUND = 0.8
"""A name counts as discovered when some word is within this PAR of it."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", type=Path, help="a SpCoDataset folder (SIGVerseV2): its sentences are recognized")
    src.add_argument("--world", choices=["room"], help="the built-in world's teaching sentences (trial = seed)")
    src.add_argument("--lattices", type=Path, help="a folder of OpenFST text lattices (000.txt, …, isyms.txt)")
    p.add_argument("--reference", type=Path, help="transcripts, one utterance a line, words spaced")
    p.add_argument("--method", choices=METHODS, default="lattice")
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--iterations", type=int, default=100)
    p.add_argument("--type-moves", type=int, default=0,
                   help="lattice/nbest1: type-based split/merge proposals after each sweep (0: none)")
    p.add_argument("--seed-offset", type=int, default=0, help="first seed (tuning on seeds apart from reported ones)")
    p.add_argument("--noise", type=float, default=1.0, help="recognizer noise level (1 = Julius-like)")
    p.add_argument("--out", type=Path, help="folder for the segmentations (seed_S.txt)")
    p.add_argument("--json", action="store_true", help="print one JSON line")


def _names(groups, where=None):
    """Romaji name alternatives -> syllable tuples, one group per place (duplicates dropped)."""
    return [tuple(tuple(romaji_to_syllables(a, path=where)) for a in g) for g in dict.fromkeys(map(tuple, groups))]


def _corpus(args, seed: int):
    """(reference words per utterance or None, place names or None, lattices or None)."""
    if args.data:
        from spcoa_jax.world.spcodataset import load_spcodataset
        data = load_spcodataset(args.data)
        ref = [sentence_to_words(s, path=args.data) for s in data.sentences]
        return ref, _names(data.place_names, args.data), None
    if args.world:
        from spcoa_jax.world.scenario import make_trial
        trial = make_trial(args.world, seed)
        return ([sentence_to_words(s) for s in trial.sentences], _names(trial.world.place_names), None)
    ref = None
    if args.reference:
        ref = [sentence_to_words(l, path=args.reference, line=n) for n, l in enumerate(read_lines(args.reference), 1)]
    return ref, None, read_lattice_dir(args.lattices)


def name_scores(names, words) -> np.ndarray:
    """Per name (a tuple of alternatives), the PAR of the discovered word closest to it."""
    vocab = sorted({w for ws in words for w in ws}) or [()]
    pairs = [(k, a, w) for k, alts in enumerate(names) for a in alts for w in vocab]
    par = par_batch([[a] for _, a, _ in pairs], [[w] for _, _, w in pairs])
    best = np.full(len(names), -np.inf)
    np.maximum.at(best, [k for k, _, _ in pairs], par)
    return best


def _stat(x):
    return {"mean": float(np.mean(x)), "std": float(np.std(x)), "n": int(len(x))}


def main(args: argparse.Namespace) -> int:
    per_seed: dict[str, list] = {"PAR_sentence": [], "PAR_name": [], "names_found": [], "words_per_utterance": []}
    n_names, root = None, jax.random.key(0)
    for seed in range(args.seed_offset, args.seed_offset + args.seeds):
        k_rec, k_seg = jax.random.split(jax.random.fold_in(root, seed))
        if seed == args.seed_offset or args.world:
            reference, names, lattices = _corpus(args, seed)
        if lattices is None:
            lats = recognize(k_rec, [[s for w in ws for s in w] for ws in reference], channel(args.noise)).lattices
        else:
            if reference is not None and len(reference) != len(lattices):
                raise SpcoaError(f"{len(reference)} transcripts for {len(lattices)} lattices", path=args.reference)
            lats = lattices
        options = {"type_moves": args.type_moves} if args.method != "bos" else {}
        seg = segment(k_seg, lats, method=args.method, iterations=args.iterations, **options)
        per_seed["words_per_utterance"].append(float(np.mean([len(ws) for ws in seg.words])))
        if reference is not None:
            per_seed["PAR_sentence"].append(float(par_batch(reference, seg.words).mean()))
        if names:
            per_seed["PAR_name"].append(float(np.mean(name_scores(names, seg.words))))
            distinct = list(dict.fromkeys((a,) for alts in names for a in alts))
            per_seed["names_found"].append(int((name_scores(distinct, seg.words) >= NAME_FOUND).sum()))
            n_names = len(distinct)
        if args.out:
            args.out.mkdir(parents=True, exist_ok=True)
            text = "".join(" ".join(syllables_to_romaji(w) for w in ws) + "\n" for ws in seg.words)
            write_text_atomic(args.out / f"seed_{seed}.txt", text)
    result = {"method": args.method, "seeds": args.seeds, "seed_offset": args.seed_offset,
              "iterations": args.iterations, "type_moves": args.type_moves}
    result.update({k: _stat(v) for k, v in per_seed.items() if v})
    if n_names is not None:
        result["names"] = n_names
    result["per_seed"] = {k: v for k, v in per_seed.items() if v}
    print(json.dumps(result))
    return 0
