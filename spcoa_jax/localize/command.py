"""``spcoa localize``: MCL with fixed-lag smoothing on a built-in world or a dataset stream."""

from __future__ import annotations

import argparse
import json
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from spcoa_jax.localize.concept_mcl import Utterances, concept_log_likelihood, utterances
from spcoa_jax.localize.mcl import MCLConfig, mcl, particles_at, particles_uniform
from spcoa_jax.localize.problem import Problem, arrays_only, data_problem, stack, world_problem
from spcoa_jax.localize.sensor import likelihood_field
from spcoa_jax.metrics import ear, localization_error


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--world", choices=["room", "floor"], help="a built-in world (one trial per seed)")
    source.add_argument("--data", help="a SpCoDataset folder with stream_data/ (e.g. SIGVerseV2)")
    parser.add_argument("--global", dest="global_start", action="store_true",
                        help="start from particles uniform over free space (global localization)")
    parser.add_argument("--particles", type=int, default=1000, help="M (default 1000, as in the paper)")
    parser.add_argument("--seeds", type=int, default=1, help="independent trials (default 1)")
    parser.add_argument("--lag", type=int, default=100, help="fixed-lag smoother lag (default 100)")
    parser.add_argument("--resampler", default="systematic",
                        choices=["systematic", "stratified", "multinomial", "residual"])
    parser.add_argument("--concepts", help="a folder saved by 'spcoa learn --out': localize with "
                        "the learned concepts, hearing the held-out place-name utterance at "
                        "each teaching step (the paper's Algorithm 2)")
    parser.add_argument("--json", action="store_true", help="print one JSON line (the default output)")


@partial(jax.jit, static_argnames=("num_particles", "config", "global_start"))
def localize(key, problem: Problem, theta=None, spoken: Utterances | None = None, *,
             num_particles: int, config: MCLConfig, global_start: bool):
    """One MCL run of ``problem`` → (filtered errors [T], smoothed errors [T]); with learned
    concepts ``theta`` and the utterances ``spoken``, concept-aided MCL."""
    k_init, k_run = jax.random.split(key)
    if global_start:
        start = particles_uniform(k_init, problem.grid, num_particles)
    else:
        start = particles_at(problem.stream.x0, num_particles)
    model = likelihood_field(problem.grid, problem.sensor, problem.lf_params)
    extra = None if theta is None else concept_log_likelihood
    _, trace = mcl(k_run, start, problem.stream.u, problem.stream.z, model, problem.noise, config,
                   extra=extra, extra_params=theta, extra_data=spoken)
    x_true = problem.stream.x_true
    return localization_error(trace.mean, x_true), localization_error(trace.smoothed, x_true)


def summarize(err, err_smoothed, valid, teach_steps) -> dict:
    """The command's metrics for a batch of trials ([S, T] errors) and their means over trials."""
    err, err_smoothed = np.asarray(err), np.asarray(err_smoothed)
    per_trial = {
        "mean_error_m": [float(e[v].mean()) for e, v in zip(err, valid)],
        "EAR": [float(ear(e[v])) for e, v in zip(err, valid)],
        "filtered_teaching_error_m": [float(e[t].mean()) for e, t in zip(err, teach_steps)],
        "smoothed_teaching_error_m": [float(e[t].mean()) for e, t in zip(err_smoothed, teach_steps)],
    }
    out = {k: float(np.mean(v)) for k, v in per_trial.items()}
    out["steps"] = int(valid.sum(axis=1).max())
    out["trials"] = int(err.shape[0])
    out["per_trial"] = per_trial
    return out


def main(args: argparse.Namespace) -> int:
    root = jax.random.key(0)
    keys = jax.vmap(lambda s: jax.random.fold_in(root, s))(jnp.arange(args.seeds))
    config = MCLConfig(resampler=args.resampler, lag=args.lag)
    run = partial(localize, num_particles=args.particles, config=config,
                  global_start=args.global_start)
    theta, vocab, word_weights = None, (), None
    if args.concepts:
        from spcoa_jax.concepts.store import load_theta

        theta, vocab, _, meta = load_theta(args.concepts)
        word_weights = meta.get("word_weights")
    if args.world:
        problems = [world_problem(args.world, seed) for seed in range(args.seeds)]
    else:  # one recorded stream: the trials differ only in their keys
        problems = [data_problem(args.data)] * args.seeds
    batch = stack(problems)
    spoken = None
    if theta is not None:
        steps = batch.valid.shape[1]
        spoken = jax.tree.map(lambda *xs: jnp.stack(xs), *[
            utterances(steps, t, s, vocab, word_weights)
            for t, s in zip(batch.teach_steps, batch.test_sentences)])
    err, err_s = jax.vmap(run, in_axes=(0, 0, None, 0))(keys, arrays_only(batch), theta, spoken)
    result = {"source": args.world or str(args.data), "global": args.global_start,
              "particles": args.particles, "lag": args.lag, "concepts": args.concepts,
              **summarize(err, err_s, batch.valid, batch.teach_steps)}
    print(json.dumps(result))
    return 0
