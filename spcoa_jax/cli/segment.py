"""``spcoa segment``: word discovery on a corpus, scored by PAR, segmentations written out."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from spcoa_jax.experiments.results import mean_std
from spcoa_jax.speech.discovery import discover, recognized, taught
from spcoa_jax.speech.lattice_folder import FORMATS, corpus_report, read_lattice_folder
from spcoa_jax.speech.lattice_stats import beside_simulator
from spcoa_jax.speech.segment import METHODS, TYPE_MOVES
from spcoa_jax.world.scenario import make_trial
from spcoa_jax.world.spcodataset import UNITS, load_spcodataset, position_report


def add_arguments(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", type=Path, help="a SpCoDataset folder (SIGVerseV2): its sentences are recognized")
    src.add_argument("--world", choices=["room"], help="the built-in world's teaching sentences (trial = seed)")
    src.add_argument("--lattices", type=Path,
                     help="a folder of lattices: NNN.txt / NNN.fst, isyms.txt, fstlist.txt")
    p.add_argument("--lattice-format", choices=FORMATS, default="auto",
                   help="read the text (txt) or binary (fst) OpenFST files; auto: text where there is one")
    p.add_argument("--units", choices=UNITS, help="--data: unit of the positions (default: the layout's)")
    p.add_argument("--encoding", help="text encoding of the data or lattices (default UTF-8 or Shift-JIS)")
    p.add_argument("--reference", type=Path, help="transcripts, one utterance a line, words spaced")
    p.add_argument("--method", choices=METHODS, default="lattice")
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--iterations", type=int, default=100)
    p.add_argument("--type-moves", type=int, default=TYPE_MOVES,
                   help=f"lattice/nbest1: type-based split/merge proposals after each sweep (0: none; default {TYPE_MOVES})")
    p.add_argument("--seed-offset", type=int, default=0, help="first seed (tuning on seeds apart from reported ones)")
    p.add_argument("--noise", type=float, default=1.0, help="recognizer noise level (1 = Julius-like)")
    p.add_argument("--out", type=Path, help="folder for the segmentations (seed_S.txt)")
    p.add_argument("--stats", action="store_true",
                   help="print the lattices' statistics instead of segmenting: the corpus's own "
                        "(--lattices) and the simulated recognizer's of the same reference")
    p.add_argument("--json", action="store_true", help="print one JSON line")


def _spoken(args):
    """(seed → what is segmented, what the JSON says of the data read)."""
    if args.world:
        def spoken_of(seed):
            trial = make_trial(args.world, seed)
            return taught(trial.sentences, trial.world.place_names)

        return spoken_of, {}
    if args.data:
        data = load_spcodataset(args.data, args.encoding, args.units)
        spoken = taught(data.sentences, data.place_names, args.data)
        return (lambda seed: spoken), position_report(data)
    corpus = read_lattice_folder(args.lattices, fmt=args.lattice_format, encoding=args.encoding)
    spoken = recognized(corpus.lattices, args.reference, args.encoding)
    return (lambda seed: spoken), corpus_report(corpus)


def main(args: argparse.Namespace) -> int:
    spoken_of, report = _spoken(args)
    if args.stats:
        stats = beside_simulator(spoken_of(args.seed_offset), args.seed_offset, args.noise)
        print(json.dumps({"stats": stats, "noise": args.noise,
                          "seed": args.seed_offset, **report}))
        return 0
    per_seed, n_names = discover(spoken_of, args.method, args.seeds, seed_offset=args.seed_offset,
                                 iterations=args.iterations, type_moves=args.type_moves,
                                 noise=args.noise, out=args.out)
    result = {"method": args.method, "seeds": args.seeds, "seed_offset": args.seed_offset,
              "iterations": args.iterations, "type_moves": args.type_moves, **report}
    result.update({k: mean_std(v) for k, v in per_seed.items()})
    if n_names is not None:
        result["names"] = n_names
    result["per_seed"] = per_seed
    print(json.dumps(result))
    return 0
