"""``spcoa bench gibbs``: Gibbs chain-iterations per second on synthetic data (the blocked
sampler, or ``--sampler collapsed``)."""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

from spcoa_jax.concepts.fit import _fit_chains, chain_keys
from spcoa_jax.concepts.gibbs import SAMPLERS, X_SD
from spcoa_jax.concepts.hyper import Hyper


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--chains", type=int, default=1000)
    parser.add_argument("--N", type=int, default=90)
    parser.add_argument("--L", type=int, default=50)
    parser.add_argument("--K", type=int, default=50)
    parser.add_argument("--V", type=int, default=200)
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--resample-x", action="store_true",
                        help="include eq. 21's position draw in every sweep")
    parser.add_argument("--sampler", default="blocked", choices=SAMPLERS,
                        help="how C_t is drawn (see spcoa_jax/concepts/gibbs.py)")


def synthetic(key, N: int, V: int, places: int = 8, words_per_utterance: int = 5):
    """Positions around ``places`` centres (metres) and bags of words with one name per place."""
    k_place, k_x, k_w = jax.random.split(key, 3)
    place = jax.random.randint(k_place, (N,), 0, places)
    centres = jnp.stack([jnp.cos(jnp.arange(places)), jnp.sin(jnp.arange(places))], 1) * 3.0
    x = centres[place] + 0.2 * jax.random.normal(k_x, (N, 2))
    others = jax.random.randint(k_w, (N, words_per_utterance - 1), places, V)
    tokens = jnp.concatenate([place[:, None], others], axis=1)
    O = jax.vmap(lambda t: jnp.zeros(V).at[t].add(1.0))(tokens)
    return x, O


def run(args: argparse.Namespace) -> dict:
    hyper = Hyper(L=args.L, K=args.K)
    x, O = synthetic(jax.random.key(0), args.N, args.V)
    keys = chain_keys(jax.random.key(1), args.chains)

    def run_once():
        jax.block_until_ready(_fit_chains(keys, x, O, None, hyper, args.iterations, 0,
                                          args.resample_x, X_SD, args.sampler))

    t0 = time.perf_counter()
    run_once()
    compile_s = time.perf_counter() - t0
    best, cpu = float("inf"), float("inf")
    for _ in range(args.repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        run_once()
        best, cpu = min(best, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
    return {"chain_iterations_per_s": args.chains * args.iterations / best,
            "seconds": best, "cpu_seconds": cpu, "compile_and_first_run_s": compile_s,
            "resample_x": args.resample_x, "sampler": args.sampler, "chains": args.chains,
            "iterations": args.iterations, "N": args.N, "L": args.L, "K": args.K, "V": args.V}
