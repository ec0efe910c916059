"""Utterance-iterations per second of the ``lattice`` word discovery, on simulated lattices or
on a folder of real ones."""

from __future__ import annotations

import time
from pathlib import Path

import jax
import numpy as np

from spcoa_jax.data import sigverse_v2
from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.lattice_folder import read_lattice_folder
from spcoa_jax.speech.recognizer import recognize
from spcoa_jax.speech.segment import TYPE_MOVES, gibbs
from spcoa_jax.speech.syllables import kana_to_syllables
from spcoa_jax.world.spcodataset import load_spcodataset

_CHUNK = 1000
"""Utterances recognized per call: the recognizer's uniforms for 10,000 at once would fill GiBs."""


def simulated_corpus(key, n: int):
    """``n`` lattices: SIGVerseV2's sentences in turn, each through the default recognizer with its
    own noise, so that copies of a sentence are different lattices (as repeated teaching is)."""
    spoken = [kana_to_syllables(s.replace(" ", "")) for s in load_spcodataset(sigverse_v2()).sentences]
    sentences = [spoken[k % len(spoken)] for k in range(n)]
    # the first chunk keeps ``key`` itself: the default 90 are the lattices earlier benchmarks used
    return [lat for c, lo in enumerate(range(0, n, _CHUNK))
            for lat in recognize(jax.random.fold_in(key, c) if c else key, sentences[lo:lo + _CHUNK]).lattices]


def segment_throughput(iterations: int = 100, utterances: int | None = None,
                       beam: float | None = None, type_moves: int = TYPE_MOVES,
                       lattices: Path | None = None) -> dict:
    """Utterance-iterations per second of ``iterations`` sweeps of ``gibbs`` over a
    :func:`simulated_corpus` of ``utterances`` (default 90), or over the lattice folder
    ``lattices`` (:func:`~spcoa_jax.speech.lattice_folder.read_lattice_folder`, as ``spcoa segment
    --lattices`` reads it). ``beam``: the candidate-word beam, None for ``gibbs``'s;
    ``type_moves``: type-based proposals after each sweep. The whole ``gibbs`` call is timed
    (candidate enumeration and the final decoding included); the recognizer and the reading are
    not. ``run_s`` (= ``seconds``) is that call, ``compile_s`` the warm-up call before it (one
    sweep over 4 utterances: mostly loading or compiling the numba draw)."""
    if lattices is not None and utterances is not None:
        raise SpcoaError("give --utterances (simulated lattices) or --lattices (a folder), not "
                         "both", key="utterances")
    if lattices is None:
        lats = simulated_corpus(jax.random.key(0), 90 if utterances is None else utterances)
    else:
        lats = read_lattice_folder(lattices).lattices
    options = {"type_moves": type_moves, **({} if beam is None else {"beam": beam})}
    t = time.perf_counter()
    gibbs(jax.random.key(1), lats[:4], 1, **options)  # warm-up: the compiled draw loads or compiles
    compile_s = time.perf_counter() - t
    t, cpu = time.perf_counter(), time.process_time()
    gibbs(jax.random.key(2), lats, iterations, **options)
    seconds, cpu = time.perf_counter() - t, time.process_time() - cpu
    return {"lattices": "simulated SIGVerseV2" if lattices is None else str(lattices),
            "utterances": len(lats), "iterations": iterations, **options,
            "utterance_iterations_per_s": len(lats) * iterations / seconds,
            "seconds": seconds, "run_s": seconds, "compile_s": compile_s,
            # the CPU time too: on a shared machine the wall clock also counts other processes
            "utterance_iterations_per_cpu_s": len(lats) * iterations / cpu,
            "nodes_mean": float(np.mean([l.n_nodes for l in lats])),
            "arcs_mean": float(np.mean([l.src.size for l in lats]))}
