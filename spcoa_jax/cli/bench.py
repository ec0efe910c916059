"""``spcoa bench NAME --json``: each benchmark prints one JSON line of throughput numbers.

A benchmark is a library function whose keyword arguments are its options here and which
returns a dict; timings exclude compilation (every benchmark runs its jitted function once
before the clock starts). ``compile_s`` is the cost of that first call (compiling, or loading
from the persistent compilation cache: ``spcoa --no-cache bench ...`` times a cold compile;
each benchmark says how it is measured), ``run_s`` the timed run.
"""

from __future__ import annotations

import argparse
import inspect
import json
from pathlib import Path

import jax

from spcoa_jax.concepts.bench import gibbs_throughput
from spcoa_jax.concepts.fit import WORD_MODES
from spcoa_jax.concepts.gibbs import SAMPLERS
from spcoa_jax.localize.bench import mcl_throughput
from spcoa_jax.navigate.bench import navigate_throughput
from spcoa_jax.speech.bench import segment_throughput
from spcoa_jax.speech.segment import TYPE_MOVES


def _mcl_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--particles", type=int, default=100_000)
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--lag", type=int, default=0, help="fixed-lag smoothing lag (0 = off)")
    p.add_argument("--map-scale", type=int, default=1,
                   help="tile the map S x S and start the particles uniform over it")


def _segment_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--iterations", type=int, default=100)
    p.add_argument("--utterances", type=int, default=None,
                   help="corpus size: SIGVerseV2's 90 sentences repeated, each copy recognized "
                        "afresh (default 90)")
    p.add_argument("--lattices", type=Path, default=None,
                   help="time a folder of real lattices instead (NNN.txt / NNN.fst, isyms.txt, "
                        "fstlist.txt; as spcoa segment --lattices reads it)")
    p.add_argument("--beam", type=float, default=None, help="candidate-word beam (default: gibbs's)")
    p.add_argument("--type-moves", type=int, default=TYPE_MOVES,
                   help=f"type-based proposals after each sweep (default {TYPE_MOVES})")


def _gibbs_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--chains", type=int, default=1000)
    p.add_argument("--N", type=int, default=90)
    p.add_argument("--L", type=int, default=50)
    p.add_argument("--K", type=int, default=50)
    p.add_argument("--V", type=int, default=200)
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--resample-x", action="store_true",
                   help="include eq. 21's position draw in every sweep")
    p.add_argument("--sampler", default="blocked", choices=SAMPLERS,
                   help="how C_t is drawn (see spcoa_jax/concepts/gibbs.py)")
    p.add_argument("--words", default="all", choices=WORD_MODES,
                   help="word model; 'templates' (the engine's default) and 'switch' need "
                        "--sampler collapsed")
    p.add_argument("--hyper-prior", action="store_true",
                   help="draw β0 and V0 from their hyper-priors every sweep")
    p.add_argument("--trace", action="store_true",
                   help="record each sweep's log joint and number of concepts (spcoa learn's R̂)")


def _navigate_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", default=None,
                   help="a dataset folder whose map is planned on (default: the built-in floor)")
    p.add_argument("--resolution", type=float, default=0.1, help="planning cell size (m)")
    p.add_argument("--horizon", type=int, default=200, help="steps T of a Viterbi path")
    p.add_argument("--map-scale", type=int, default=1, help="tile the map S x S")
    p.add_argument("--commands", type=int, default=8, help="goal densities planned at once")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--connectivity", type=int, default=8, choices=(4, 8))


BENCHMARKS = {
    "mcl": (mcl_throughput, _mcl_options,
            "MCL throughput: the likelihood-field model in the full MCL scan on the built-in room"),
    "segment": (segment_throughput, _segment_options,
                "utterance-iterations per second of the lattice word discovery"),
    "gibbs": (gibbs_throughput, _gibbs_options,
              "Gibbs chain-iterations per second on synthetic data"),
    "navigate": (navigate_throughput, _navigate_options,
                 "seconds of a T-step Viterbi path over every free cell, and of A*"),
}
"""Benchmark name → (its function, its options, help)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="benchmark", required=True)
    for name, (function, options, help_text) in BENCHMARKS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--json", action="store_true", help="print one JSON line (the default output)")
        options(p)
        p.set_defaults(_bench=function)


def device_name() -> str:
    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', d.platform)} x{jax.device_count()}"


def main(args: argparse.Namespace) -> int:
    options = {k: getattr(args, k) for k in inspect.signature(args._bench).parameters}
    result = {"benchmark": args.benchmark, **args._bench(**options), "device": device_name()}
    print(json.dumps(result))
    return 0
