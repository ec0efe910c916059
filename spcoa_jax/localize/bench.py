"""MCL throughput: the likelihood-field model inside the full MCL scan (motion, weighting,
ESS-triggered resampling) on the built-in room, plus the sensor model alone.

``map_scale`` = S tiles the room's map S × S and starts the particles uniform over the whole
tiled map (global localization), so that the likelihood-field lookups really touch a map S² times
larger: that is what a bigger map costs (the table outgrows the caches), not the tracking case,
whose particles stay in one corner whatever the map's size."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from spcoa_jax.localize.mcl import MCLConfig, mcl, particles_at, particles_uniform
from spcoa_jax.localize.presets import BUILTIN
from spcoa_jax.localize.problem import field_params, world_problem
from spcoa_jax.robot.sensor import likelihood_field
from spcoa_jax.timing import best_seconds


def _tiled(grid, scale: int):
    """The grid repeated ``scale`` × ``scale`` times from the same origin."""
    tile = lambda a: jnp.tile(a, (scale, scale))
    return grid._replace(occupancy=tile(grid.occupancy), unknown=tile(grid.unknown))


def mcl_throughput(particles: int = 100_000, steps: int = 50, repeats: int = 3, lag: int = 0,
                   map_scale: int = 1) -> dict:
    """Particle-steps and beam evaluations per second of ``steps`` MCL steps of ``particles``
    particles (best of ``repeats``), with fixed-lag smoothing of ``lag`` steps, on the room's
    map tiled ``map_scale`` × ``map_scale``; and of the sensor model alone. ``run_s`` (=
    ``seconds``) is the best timed run of the MCL scan, ``compile_s`` what its first call took
    beyond that (compiling, or loading from the persistent compilation cache)."""
    problem = world_problem("room", 0, beam_stride=1)
    stream = problem.stream
    u, z = stream.u[: steps], stream.z[: steps]
    grid = _tiled(problem.grid, map_scale)
    model = likelihood_field(grid, problem.sensor, field_params(BUILTIN.likelihood_field))
    start = (particles_at(stream.x0, particles) if map_scale == 1 else
             particles_uniform(jax.random.key(1), grid, particles))
    config = MCLConfig(lag=lag)
    key = jax.random.key(0)
    seconds, compile_s = best_seconds(
        lambda: mcl(key, start, u, z, model, problem.noise, config), repeats)
    sensor_only = jax.jit(lambda z_t, x: model.log_likelihood(z_t, x))
    sensor_seconds, _ = best_seconds(lambda: sensor_only(z[0], start.x), repeats * 5)
    steps, beams = int(u.shape[0]), int(z.shape[1])
    return {
        "particles": particles, "beams": beams, "steps": steps, "lag": lag,
        "seconds": seconds, "run_s": seconds, "compile_s": compile_s,
        "beam_evals_per_s": particles * beams * steps / seconds,
        "particle_steps_per_s": particles * steps / seconds,
        "sensor_only_beam_evals_per_s": particles * beams / sensor_seconds,
        "map_scale": map_scale, "map_cells": int(grid.occupancy.size),
    }
