"""Gibbs chain-iterations per second on synthetic data (``spcoa bench gibbs``)."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp

from spcoa_jax.concepts.fit import SWITCH_MODES, ModelSpec, _fit_chains, chain_keys
from spcoa_jax.concepts.gibbs import X_SD
from spcoa_jax.concepts.hyper import Hyper
from spcoa_jax.concepts.hyperprior import BETA_BG_GRID, FIXED, HyperPrior
from spcoa_jax.errors import SpcoaError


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


def gibbs_throughput(chains: int = 1000, N: int = 90, L: int = 50, K: int = 50, V: int = 200,
                     iterations: int = 20, repeats: int = 2, resample_x: bool = False,
                     sampler: str = "blocked", words: str = "all",
                     hyper_prior: bool = False, trace: bool = False) -> dict:
    """Chain-iterations per second of ``chains`` chains of ``iterations`` sweeps (best of
    ``repeats``) on :func:`synthetic` data of N utterances over V words, with L concepts and K
    position distributions; ``resample_x`` adds eq. 21's position draw to every sweep;
    ``sampler`` is how C_t is drawn (:data:`~spcoa_jax.concepts.gibbs.SAMPLERS`), ``words``
    the word model (``"switch"``: :mod:`~spcoa_jax.concepts.switch`), ``hyper_prior`` adds the
    draws of β0 and V0 (:mod:`~spcoa_jax.concepts.hyperprior`), ``trace`` each sweep's log
    joint and number of concepts (what ``spcoa learn`` records for R̂)."""
    if words == "mi":
        raise SpcoaError("the benchmark runs one fit: words 'all', 'switch' or 'templates'",
                         key="words")
    if words in SWITCH_MODES and sampler != "collapsed":
        raise SpcoaError(f"words {words!r} needs sampler 'collapsed'", key="sampler")
    prior = HyperPrior() if hyper_prior else FIXED
    if hyper_prior and words == "templates":   # as the commands' default model draws it
        prior = prior._replace(beta_bg=BETA_BG_GRID)
    # every chain from the coin, as the benchmark always ran (the start costs nothing a sweep)
    spec = ModelSpec(Hyper(L=L, K=K), words, sampler, prior, switch_start="coin")
    x, O = synthetic(jax.random.key(0), N, V)
    keys = chain_keys(jax.random.key(1), chains)

    def run_once():
        jax.block_until_ready(_fit_chains(keys, x, O, None, spec, iterations, 0, resample_x,
                                          X_SD, trace))

    t0 = time.perf_counter()
    run_once()
    compile_s = time.perf_counter() - t0
    best, cpu = float("inf"), float("inf")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        run_once()
        best, cpu = min(best, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
    return {"chain_iterations_per_s": chains * iterations / best,
            "seconds": best, "run_s": best, "compile_s": max(compile_s - best, 0.0),
            "cpu_seconds": cpu, "compile_and_first_run_s": compile_s,
            "resample_x": resample_x, "sampler": sampler, "words": words,
            "hyper_prior": hyper_prior, "trace": trace, "chains": chains,
            "iterations": iterations, "N": N, "L": L, "K": K, "V": V}
