"""Utterance-iterations per second of the ``lattice`` word discovery on simulated lattices."""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from spcoa_jax.data import sigverse_v2
from spcoa_jax.speech.recognizer import recognize
from spcoa_jax.speech.segment import gibbs
from spcoa_jax.speech.syllables import kana_to_syllables
from spcoa_jax.world.spcodataset import load_spcodataset

_CHUNK = 1000
"""Utterances recognized per call: the recognizer's uniforms for 10,000 at once would fill GiBs."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--iterations", type=int, default=100)
    p.add_argument("--utterances", type=int, default=90,
                   help="corpus size: SIGVerseV2's 90 sentences repeated, each copy recognized afresh")
    p.add_argument("--beam", type=float, default=None, help="candidate-word beam (default: gibbs's)")
    p.add_argument("--type-moves", type=int, default=0, help="type-based proposals after each sweep")


def simulated_corpus(key, n: int):
    """``n`` lattices: SIGVerseV2's sentences in turn, each through the default recognizer with its
    own noise, so that copies of a sentence are different lattices (as repeated teaching is)."""
    spoken = [kana_to_syllables(s.replace(" ", "")) for s in load_spcodataset(sigverse_v2()).sentences]
    sentences = [spoken[k % len(spoken)] for k in range(n)]
    # the first chunk keeps ``key`` itself: the default 90 are the lattices earlier benchmarks used
    return [lat for c, lo in enumerate(range(0, n, _CHUNK))
            for lat in recognize(jax.random.fold_in(key, c) if c else key, sentences[lo:lo + _CHUNK]).lattices]


def run(args: argparse.Namespace) -> dict:
    """The whole ``gibbs`` call is timed (candidate enumeration and the final decoding included),
    the recognizer is not."""
    lats = simulated_corpus(jax.random.key(0), args.utterances)
    options = {} if args.beam is None else {"beam": args.beam}
    if args.type_moves:
        options["type_moves"] = args.type_moves
    gibbs(jax.random.key(1), lats[:4], 1)  # warm-up (nothing here is compiled)
    t, cpu = time.perf_counter(), time.process_time()
    gibbs(jax.random.key(2), lats, args.iterations, **options)
    seconds, cpu = time.perf_counter() - t, time.process_time() - cpu
    return {"utterances": len(lats), "iterations": args.iterations, **options,
            "utterance_iterations_per_s": len(lats) * args.iterations / seconds,
            "seconds": seconds,
            # the CPU time too: on a shared machine the wall clock also counts other processes
            "utterance_iterations_per_cpu_s": len(lats) * args.iterations / cpu,
            "nodes_mean": float(np.mean([l.n_nodes for l in lats])),
            "arcs_mean": float(np.mean([l.src.size for l in lats]))}
