"""MCL throughput: the likelihood-field model inside the full MCL scan (motion, weighting,
ESS-triggered resampling) on the built-in room, plus the sensor model alone.

``--map-scale S`` tiles the room's map S × S and starts the particles uniform over the whole
tiled map (global localization), so that the likelihood-field lookups really touch a map S² times
larger: that is what a bigger map costs (the table outgrows the caches), not the tracking case,
whose particles stay in one corner whatever the map's size."""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

from spcoa_jax.localize.mcl import MCLConfig, mcl, particles_at, particles_uniform
from spcoa_jax.localize.problem import world_problem
from spcoa_jax.robot.sensor import likelihood_field


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--particles", type=int, default=100_000)
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--lag", type=int, default=0, help="fixed-lag smoothing lag (0 = off)")
    parser.add_argument("--map-scale", type=int, default=1,
                        help="tile the map S x S and start the particles uniform over it")


def _best_seconds(fn, repeats: int) -> float:
    jax.block_until_ready(fn())  # compile and warm up: not timed
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - start)
    return best


def _tiled(grid, scale: int):
    """The grid repeated ``scale`` × ``scale`` times from the same origin."""
    tile = lambda a: jnp.tile(a, (scale, scale))
    return grid._replace(occupancy=tile(grid.occupancy), unknown=tile(grid.unknown))


def run(args: argparse.Namespace) -> dict:
    problem = world_problem("room", 0, beam_stride=1)
    stream = problem.stream
    u, z = stream.u[: args.steps], stream.z[: args.steps]
    grid = _tiled(problem.grid, args.map_scale)
    model = likelihood_field(grid, problem.sensor, problem.lf_params)
    start = (particles_at(stream.x0, args.particles) if args.map_scale == 1 else
             particles_uniform(jax.random.key(1), grid, args.particles))
    config = MCLConfig(lag=args.lag)
    key = jax.random.key(0)
    seconds = _best_seconds(lambda: mcl(key, start, u, z, model, problem.noise, config), args.repeats)
    sensor_only = jax.jit(lambda z_t, x: model.log_likelihood(z_t, x))
    sensor_seconds = _best_seconds(lambda: sensor_only(z[0], start.x), args.repeats * 5)
    steps, beams = int(u.shape[0]), int(z.shape[1])
    return {
        "particles": args.particles, "beams": beams, "steps": steps, "lag": args.lag,
        "seconds": seconds,
        "beam_evals_per_s": args.particles * beams * steps / seconds,
        "particle_steps_per_s": args.particles * steps / seconds,
        "sensor_only_beam_evals_per_s": args.particles * beams / sensor_seconds,
        "map_scale": args.map_scale, "map_cells": int(grid.occupancy.size),
    }
