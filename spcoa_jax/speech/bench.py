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


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--iterations", type=int, default=100)
    p.add_argument("--beam", type=float, default=None, help="candidate-word beam (default: gibbs's)")


def run(args: argparse.Namespace) -> dict:
    """SIGVerseV2's 90 sentences through the default recognizer; the whole ``gibbs`` call is timed
    (candidate enumeration included), the recognizer is not."""
    spoken = [kana_to_syllables(s.replace(" ", "")) for s in load_spcodataset(sigverse_v2()).sentences]
    lats = recognize(jax.random.key(0), spoken).lattices
    options = {} if args.beam is None else {"beam": args.beam}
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
