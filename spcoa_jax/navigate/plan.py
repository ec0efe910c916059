"""Where the words point and how to get there: the goal density of a spoken command over the
learned concepts, and the path of the Viterbi or A* planner to it.

The goal density is p(x | S, Θ) ∝ Σ_l p(S | W_l) π_l Σ_k φ_lk N(x | μ_k, Σ_k), the position
part of eq. 23 for the command's words S (SpCoNavi's emission at the path's end); the planner
maximizes its log at the end less the path's cost (:mod:`~spcoa_jax.navigate.viterbi`). A* goes
to the single most probable free cell instead, at the cheapest cost: the same objective when the
goal density is one cell, a cheaper and greedier one otherwise.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from spcoa_jax.concepts.hyper import Theta
from spcoa_jax.concepts.likelihood import log_p_x_given_O, log_position_given_concept, token_log_W
from spcoa_jax.errors import SpcoaError
from spcoa_jax.navigate.astar import astar
from spcoa_jax.navigate.costmap import NavGrid
from spcoa_jax.navigate.viterbi import move_log_weights, viterbi_jit
from spcoa_jax.robot.grid import hop_counts
from spcoa_jax.speech.reading import name_of

METHODS = ("viterbi", "astar")
HORIZON = None
"""Steps T of a Viterbi path by default: None, enough to reach every free cell
(:func:`auto_horizon`). SpCoNavi's T = 200 is 20 m of straight moves at 0.1 m: a home, not an
office floor (CC4F spans 57 m)."""
TOLERANCE = 0.5
"""Metres within which a goal counts as reached: every Σ_k of the goal density is widened by
its square. A position distribution learned from one or two teachings is tight, and its density
peak outscores a well-taught place many times its weight; within the robot's arrival tolerance
that peak is no goal of its own (chosen on SIGVerseV2 and CC4F, docs/log.md)."""
SLACK = 1.5
"""The automatic horizon's steps per hop of the shortest path to the farthest cell: room for the
cheapest path to swing wide of walls."""


class Plan(NamedTuple):
    """One command's path: its cells [n, 2] (row, col) and their centres [n, 2] (m), start to end
    with the steps spent waiting at the end dropped; its length (m), its score (log goal density
    at the end less the cost, nats), its cost (nats), and the concept it ends in (the most
    probable given the words and the end), with that concept's name; and the goal density
    [H, W] it was planned to."""

    cells: np.ndarray
    path: np.ndarray
    length_m: float
    log_likelihood: float
    cost: float
    goal_concept: int
    name: dict
    log_goal: np.ndarray


@jax.jit
def _goal_density(theta: Theta, O, xy, free):
    """[G, M] log p(x_m | O_g, Θ) for commands O [G, V] at the cell centres xy [M, 2]; −inf where
    a path may not end (``free`` [M] False)."""
    log_p = jax.vmap(lambda o: log_p_x_given_O(theta, o, xy))(O)
    return jnp.where(free[None], log_p, -jnp.inf)


def goal_log_density(theta: Theta, O, nav: NavGrid, tolerance: float = TOLERANCE) -> np.ndarray:
    """float32 [G, H, W]: the goal density of each command's words O [G, V] over the grid, each
    Σ_k widened by ``tolerance``² I (:data:`TOLERANCE`)."""
    xy = nav.centres().reshape(-1, 2)
    widened = theta._replace(Sigma=theta.Sigma + tolerance ** 2 * jnp.eye(theta.mu.shape[-1]))
    out = _goal_density(widened, jnp.asarray(O, jnp.float32), jnp.asarray(xy),
                        jnp.asarray(nav.free.ravel()))
    return np.asarray(out).reshape((-1,) + nav.shape)


def goal_concept(theta: Theta, O, xy) -> int:
    """argmax_l p(C = l | S, x, Θ) ∝ p(S | W_l) π_l p(x | C = l, Θ): the concept a path ending at
    ``xy`` reached, for the words ``O`` [V]."""
    a = (token_log_W(theta) @ jnp.asarray(O, jnp.float32) + theta.log_pi
         + log_position_given_concept(theta, jnp.asarray(xy, jnp.float32)[None])[0])
    return int(jnp.argmax(a))


def auto_horizon(nav: NavGrid, start, connectivity: int = 8) -> int:
    """:data:`SLACK` times the 8-connected hops from ``start`` to the farthest free cell it
    reaches (twice that with 4-connected moves), rounded up to a multiple of 50 so that maps of
    similar size share a compiled program."""
    hops = int(hop_counts(nav.free, np.asarray([start]))[0].max())
    steps = SLACK * hops * (2 if connectivity == 4 else 1)
    return max(50, int(-(-steps // 50) * 50))


def _plan(theta, vocab, nav, O, log_goal, cells, cost, score) -> Plan:
    keep = np.ones(len(cells), bool)
    keep[1:] = np.any(cells[1:] != cells[:-1], axis=1)
    cells = cells[keep]
    xy = nav.centres()[cells[:, 0], cells[:, 1]]
    steps = np.diff(cells, axis=0)
    length = float(np.sum(np.hypot(steps[:, 0], steps[:, 1])) * nav.resolution)
    concept = goal_concept(theta, O, xy[-1])
    return Plan(cells, xy, length, float(score), float(cost), concept,
                name_of(theta.log_W[concept], vocab), log_goal)


def plan_paths(theta: Theta, vocab, nav: NavGrid, start_xy, O, *, method: str = "viterbi",
               horizon: int | None = HORIZON, connectivity: int = 8,
               tolerance: float = TOLERANCE) -> tuple[list[Plan], float, int]:
    """(one :class:`Plan` per command O [G, V] from ``start_xy``, seconds the planning took, the
    goal densities included, the horizon T used). ``method``: one of :data:`METHODS`."""
    if method not in METHODS:
        raise SpcoaError(f"unknown method {method!r}, expected one of {', '.join(METHODS)}",
                         key="method")
    begin = time.perf_counter()
    O = np.atleast_2d(np.asarray(O, np.float32))
    start = nav.cell(start_xy, "the start")
    log_goal = goal_log_density(theta, O, nav, tolerance)
    log_move = move_log_weights(nav, connectivity)
    plans = []
    if method == "viterbi":
        horizon = auto_horizon(nav, start, connectivity) if horizon is None else horizon
        paths = viterbi_jit(jnp.asarray(log_move), jnp.asarray(start), jnp.asarray(log_goal),
                            horizon, connectivity)
        cells, cost, score = map(np.asarray, (paths.cells, paths.cost, paths.score))
        for g in range(len(O)):
            if not np.isfinite(score[g]):
                raise SpcoaError(f"command {g + 1}: no free cell is reachable from the start in "
                                 f"{horizon} steps (try a longer --horizon)")
            plans.append(_plan(theta, vocab, nav, O[g], log_goal[g], cells[g], cost[g],
                               score[g]))
    else:
        for g in range(len(O)):
            goal = np.unravel_index(int(np.argmax(log_goal[g])), nav.shape)
            cells, cost = astar(nav, log_move, start, (int(goal[0]), int(goal[1])), connectivity)
            plans.append(_plan(theta, vocab, nav, O[g], log_goal[g], cells, cost,
                               log_goal[g][goal] - cost))
    return plans, time.perf_counter() - begin, horizon
