"""``spcoa bench navigate``: seconds of a T-step Viterbi path over every free cell, and of A*.

The map is a dataset's (``data``; SIGVerseV2's is the issue's reference) or the built-in floor's,
coarsened to ``resolution`` and tiled ``map_scale`` × ``map_scale``. The goal densities are
``commands`` Gaussian bumps (σ = 0.5 m) at free cells the start reaches within the horizon, so
A* has a reachable goal; the planner's cost does not depend on their values. Viterbi is timed as
one call for all commands (one forward pass, one back-trace each), best of ``repeats``;
``compile_s`` is what its first call took beyond that. A* is timed per command.
"""

from __future__ import annotations

import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.navigate.astar import astar
from spcoa_jax.navigate.costmap import nav_grid, tiled
from spcoa_jax.navigate.evaluate import start_positions
from spcoa_jax.navigate.viterbi import forward, move_log_weights, viterbi_jit
from spcoa_jax.timing import best_seconds
from spcoa_jax.world.scenario import make_trial
from spcoa_jax.world.spcodataset import read_map


def _map(data):
    if data is None:
        return make_trial("floor", 0).grid
    grid, _ = read_map(Path(data))
    if grid is None:
        raise SpcoaError("the dataset has no map", path=data)
    return grid


def navigate_throughput(data: str | None = None, resolution: float = 0.1, horizon: int = 200,
                        map_scale: int = 1, commands: int = 8, repeats: int = 3,
                        connectivity: int = 8) -> dict:
    """Viterbi and A* seconds on the map (module docstring)."""
    nav = tiled(nav_grid(_map(data), resolution), map_scale)
    start = nav.cell(start_positions(nav, 1, seed=0)[0], "the start")
    log_move = jnp.asarray(move_log_weights(nav, connectivity))
    m_T, _ = forward(log_move, jnp.asarray(start), horizon, connectivity)
    reach = np.argwhere(np.isfinite(np.asarray(m_T)))
    goals = reach[np.random.default_rng(1).choice(len(reach), commands, replace=False)]
    rc = np.stack(np.mgrid[0:nav.shape[0], 0:nav.shape[1]], -1) * nav.resolution
    log_goal = np.stack([-0.5 * np.sum((rc - g * nav.resolution) ** 2, -1) / 0.25 for g in goals])
    log_goal = jnp.asarray(np.where(nav.free[None], log_goal, -np.inf), jnp.float32)
    best, compile_s = best_seconds(
        lambda: viterbi_jit(log_move, jnp.asarray(start), log_goal, horizon, connectivity), repeats)
    log_move_host = np.asarray(log_move)
    begin = time.perf_counter()
    for g in goals:
        astar(nav, log_move_host, start, (int(g[0]), int(g[1])), connectivity)
    astar_s = (time.perf_counter() - begin) / commands
    return {"map": data or "world:floor", "resolution": nav.resolution, "map_scale": map_scale,
            "map_cells": int(nav.free.size), "free_cells": int(nav.free.sum()),
            "horizon": horizon, "commands": commands, "connectivity": connectivity,
            "viterbi_s": best, "viterbi_per_command_s": best / commands,
            "compile_s": compile_s, "astar_s_per_path": astar_s,
            "run_s": best, "repeats": repeats}
