"""``spcoa learn``: learn spatial concepts from a SpCoDataset folder, explicit files or the
built-in room, with the transcripts' words or recognized and segmented speech; report ARI and
place-name PAR."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from spcoa_jax.atomic import write_atomic
from spcoa_jax.concepts.fit import SELECTIONS, WORD_MODES, ModelSpec
from spcoa_jax.concepts.gibbs import SAMPLERS, SWITCH_STARTS
from spcoa_jax.concepts.hyper import Hyper
from spcoa_jax.concepts.online import ONLINE_HYPER, OnlineSettings
from spcoa_jax.concepts.store import save_theta
from spcoa_jax.errors import SpcoaError
from spcoa_jax.experiments.baselines import BASELINES, kmeans_report
from spcoa_jax.experiments.config import MODELS, Learning, Speech
from spcoa_jax.experiments.learning import (
    DIAGNOSTICS,
    concept_names,
    learn_seeds,
    learning_warnings,
    model_spec,
    top_words,
)
from spcoa_jax.experiments.online import ONLINE_JSON, online_seeds, read_clouds, step_seconds
from spcoa_jax.experiments.results import mean_std
from spcoa_jax.experiments.teaching import dataset_teaching, world_teaching
from spcoa_jax.speech.corpus import TRANSCRIPTS
from spcoa_jax.speech.lattice_folder import FORMATS, corpus_report, read_lattice_folder
from spcoa_jax.speech.segment import METHODS
from spcoa_jax.speech.syllables import ROMAJI_NOTE, kana_sentences
from spcoa_jax.world.scenario import make_trial
from spcoa_jax.world.spcodataset import UNITS, load_teaching, position_report


def add_arguments(parser: argparse.ArgumentParser) -> None:
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", help="SpCoDataset folder (e.g. .../SIGVerseV2)")
    src.add_argument("--world", choices=["room"], help="built-in simulated world (trial = seed)")
    src.add_argument("--positions", help="explicit files: teaching positions (x y a line)")
    parser.add_argument("--sentences", help="explicit files: one utterance a line, words spaced")
    parser.add_argument("--labels", help="explicit files: each utterance's concept (for ARI)")
    parser.add_argument("--names", help="explicit files: the place names per label")
    parser.add_argument("--units", choices=UNITS,
                        help="unit of the positions (default: the layout's; explicit files: m)")
    parser.add_argument("--encoding", help="text encoding of the data (default UTF-8 or Shift-JIS)")
    parser.add_argument("--words", choices=(TRANSCRIPTS,) + METHODS,
                        help="the sentences' own words (the default), or recognized and "
                             "segmented speech (with --lattices: those lattices, default "
                             "'lattice'; else the simulated recognizer's)")
    parser.add_argument("--lattices", type=Path,
                        help="the utterances' real recognition: a folder of lattices (NNN.txt / "
                             "NNN.fst, isyms.txt, fstlist.txt), one per teaching position")
    parser.add_argument("--lattice-format", default="auto", choices=FORMATS,
                        help="which lattice files to read where both are present")
    parser.add_argument("--syllable-features", action=argparse.BooleanOptionalAction,
                        default=None,
                        help="with lattice or nbest1 words, also count each utterance's "
                             "syllables (its best path's), so that a name segmented in "
                             "different ways still shares evidence (default on; with "
                             "--online off: there they merge places, docs/log.md)")
    parser.add_argument("--segment-iterations", type=int, default=100,
                        help="sweeps of the word segmentation (lattice, nbest1)")
    parser.add_argument("--model", default="spcoa", choices=MODELS)
    parser.add_argument("--chains", type=int, default=64)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--seed-offset", type=int, default=0,
                        help="first seed (explore settings on seeds apart from the reported ones)")
    parser.add_argument("--iterations", type=int, default=100)
    parser.add_argument("--anneal", type=int, default=0, help="sweeps of word-likelihood annealing")
    parser.add_argument("--select", default="joint", choices=SELECTIONS)
    default = ModelSpec()   # the library's model: one default for fit and the commands
    parser.add_argument("--sampler", default=default.sampler, choices=SAMPLERS,
                        help="C_t collapsed over W, φ, π, or blocked given them (the paper)")
    parser.add_argument("--word-model", "--word-selection", dest="word_selection",
                        default=default.words, choices=WORD_MODES,
                        help="'templates': each token a concept word or a word of the "
                             "utterance's sentence template; 'switch': one background for all; "
                             "'mi': words "
                             "weighted by mutual information with place; 'all': the paper's")
    parser.add_argument("--hyper-prior", action=argparse.BooleanOptionalAction, default=True,
                        help="draw β0 and V0 from their hyper-priors (default on)")
    parser.add_argument("--split-merge", type=int, default=default.split_merge, metavar="N",
                        help="split-merge proposals of whole concepts a sweep (collapsed sampler)")
    parser.add_argument("--switch-start", default=default.switch_start, choices=SWITCH_STARTS,
                        help="the switch models' start: each token a fair coin, every token a "
                             "background word, half the chains each (mixed), or half from the "
                             "coin and half from the rarest words (rare)")
    parser.add_argument("--top", type=int, default=3, help="top words reported per concept")
    parser.add_argument("--out", help="folder for the first seed's selected Θ")
    parser.add_argument("--baseline", choices=BASELINES,
                        help="also report k-means on the positions alone (needs labels)")
    parser.add_argument("--json", action="store_true", help="print one JSON line")
    parser.add_argument("--online", action="store_true",
                        help="learn as the robot goes: the teaching events one at a time, in "
                             "their order, through a particle filter (concepts/online.py)")
    parser.add_argument("--particles", type=int, default=OnlineSettings().particles,
                        help="--online: the particles R")
    parser.add_argument("--lag", type=int, default=OnlineSettings().lag,
                        help="--online: the last events a step rejuvenates (0: none)")
    parser.add_argument("--rejuvenate", type=int, default=OnlineSettings().sweeps,
                        metavar="SWEEPS", help="--online: Gibbs sweeps over that lag a step")
    parser.add_argument("--segment-sweeps", type=int, default=OnlineSettings().segment_sweeps,
                        help="--online --words lattice: the segmenter's sweeps over the lag a "
                             "step")
    parser.add_argument("--clouds", metavar="NPZ",
                        help="--online: each teaching event's position as a cloud of poses "
                             "(points [N, M, 2] in metres and optional weights [N, M]: the "
                             "localizer's particles at the teaching times), not a point")


def _teaching(args):
    """(seed → its teaching, what the JSON says of the data read, the lattices or None)."""
    if args.world is not None:
        if args.lattices is not None:
            raise SpcoaError("a built-in world's speech is the simulated recognizer's: "
                             "--lattices goes with --data or --positions", key="lattices")
        return (lambda seed: world_teaching(make_trial(args.world, seed))), {}, None
    data = load_teaching(args.data, positions=args.positions, sentences=args.sentences,
                         labels=args.labels, names=args.names, units=args.units,
                         encoding=args.encoding, lattices=args.lattices is not None)
    sentences, romaji = kana_sentences(data.sentences, args.sentences or args.data)
    if romaji:  # what spcoa segment --out writes, read as the kana it spells
        data = data._replace(sentences=sentences, notes=data.notes + (ROMAJI_NOTE,))
    teaching = dataset_teaching(data)
    report = position_report(data)
    lattices = None
    if args.lattices is not None:
        corpus = read_lattice_folder(args.lattices, fmt=args.lattice_format,
                                     encoding=args.encoding)
        if len(corpus.lattices) != len(teaching.x):
            raise SpcoaError(f"{len(corpus.lattices)} lattices for {len(teaching.x)} teaching "
                             f"positions ({args.data or args.positions}): expected one lattice "
                             "per utterance, in the positions' order", path=args.lattices)
        lattices = corpus.lattices
        report = {**report, **corpus_report(corpus)}
    return (lambda seed: teaching), report, lattices


def main(args: argparse.Namespace) -> int:
    teaching_of, report, lattices = _teaching(args)
    if args.words is None:
        args.words = TRANSCRIPTS if lattices is None else "lattice"
    if args.syllable_features is None:
        args.syllable_features = (Learning if args.online else Speech)().syllable_features
    if args.online:
        return _online(args, teaching_of, report, lattices)
    if args.clouds is not None:
        raise SpcoaError("clouds of poses are read by the online learner: add --online",
                         key="clouds")
    baseline = (kmeans_report(teaching_of, args.seeds, args.seed_offset)
                if args.baseline == "kmeans" else None)
    spec = model_spec(args.model, Hyper(), words=args.word_selection, sampler=args.sampler,
                      hyper_prior=args.hyper_prior, split_merge=args.split_merge,
                      switch_start=args.switch_start)
    hyper = spec.hyper
    scores, first = learn_seeds(teaching_of, args.seeds, spec, seed_offset=args.seed_offset,
                                speech=args.words, lattices=lattices,
                                syllable_features=args.syllable_features,
                                segment_iterations=args.segment_iterations, chains=args.chains,
                                iterations=args.iterations, anneal=args.anneal,
                                select=args.select, trace=True)
    result = {"model": args.model, "words": args.words, "chains": args.chains,
              "seeds": args.seeds, "seed_offset": args.seed_offset,
              "iterations": args.iterations,
              "data": args.data or args.positions or f"world:{args.world}", **report,
              **({"lattice_folder": str(args.lattices)} if lattices is not None else {}),
              "syllable_features": args.syllable_features and args.words in ("lattice", "nbest1"),
              "word_selection": spec.words, "sampler": spec.sampler,
              "split_merge": spec.split_merge, "switch_start": spec.switch_start,
              "hyper_prior": [k for k, v in spec.prior._asdict().items() if v is not None],
              **{k: mean_std(scores[k]) for k in ("ARI_C", "ARI_i") if scores[k]},
              "concepts_used": mean_std(scores["concepts_used"]),
              **{k: mean_std(scores[k]) for k in DIAGNOSTICS},
              "top_words": top_words(first, hyper.L, args.top),
              "names": concept_names(first, hyper.L),
              "warnings": learning_warnings(scores),
              "per_seed": {k: scores[k] for k in ("ARI_C", "ARI_i", "concepts_used")
                           if scores[k]}}
    if scores["PAR_name"]:
        result["PAR_name"] = mean_std(scores["PAR_name"])
    if baseline is not None:
        result["kmeans"] = baseline
    if args.out:
        save_theta(args.out, first.state.theta, first.corpus.vocab, hyper,
                   {"word_weights": np.asarray(first.fit.word_weights).tolist(),
                    "word_counts": np.asarray(first.corpus.O).sum(0).tolist(),
                    "model": args.model, "words": args.words})
        result["out"] = str(args.out)
    for warning in result["warnings"]:
        print(f"spcoa learn: warning: {warning}", file=sys.stderr)
    print(json.dumps(result, ensure_ascii=False))
    return 0


def _online(args, teaching_of, report, lattices) -> int:
    """``--online``: the seeds learned online; the JSON of batch learning's scores, plus
    ``per_step`` (the first seed's) and the step times."""
    for flag in ("particles", "lag", "rejuvenate", "segment_sweeps"):
        if getattr(args, flag) < (1 if flag == "particles" else 0):
            name = flag.replace("_", "-")
            raise SpcoaError(f"expected --{name} >= {1 if flag == 'particles' else 0}",
                             key=name)
    settings = OnlineSettings(args.particles, args.lag, args.rejuvenate,
                              segment_sweeps=args.segment_sweeps)
    if args.clouds is not None and args.world is not None:
        raise SpcoaError("a built-in world's positions change with the seed: --clouds goes "
                         "with --data or --positions", key="clouds")
    clouds = (None if args.clouds is None else
              read_clouds(args.clouds, teaching_of(args.seed_offset).x))
    scores, first = online_seeds(teaching_of, args.seeds, ONLINE_HYPER, settings,
                                 seed_offset=args.seed_offset, speech=args.words,
                                 lattices=lattices, syllable_features=args.syllable_features,
                                 clouds=clouds)
    result = {"model": "online", "words": args.words, "seeds": args.seeds,
              "seed_offset": args.seed_offset,
              "data": args.data or args.positions or f"world:{args.world}", **report,
              "particles": settings.particles, "lag": settings.lag,
              "rejuvenate": settings.sweeps, "ess": settings.ess, "word_model": settings.words,
              **({"lattice_folder": str(args.lattices)} if lattices is not None else {}),
              **({"clouds": {"file": str(args.clouds), "poses": int(clouds[0].shape[1])}}
                 if clouds is not None else {}),
              **({"segment_sweeps": settings.segment_sweeps,
                  "syllable_features": args.syllable_features} if args.words == "lattice"
                 else {}),
              **{k: mean_std(scores[k]) for k in ("ARI_C", "ARI_i", "PAR_sentence")
                 if scores[k]},
              "concepts_used": mean_std(scores["concepts_used"]),
              "seconds": mean_std(scores["seconds"]),
              "step_seconds": step_seconds(first["per_step"]),
              "names": first["names"], "per_step": first["per_step"],
              "per_seed": {k: scores[k] for k in ("ARI_C", "ARI_i", "PAR_sentence",
                                                  "concepts_used", "seconds") if scores[k]}}
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        write_atomic(out / ONLINE_JSON, json.dumps(result, ensure_ascii=False).encode())
        result["out"] = str(out)
    print(json.dumps(result, ensure_ascii=False))
    return 0
