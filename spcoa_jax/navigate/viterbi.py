"""The most probable path of T steps over every free cell: exact max-product (Viterbi) in JAX.

A path x_0 … x_T starts at a given cell; each step stays or moves to one of the 4 or 8
neighbours, at the cost of :mod:`~spcoa_jax.navigate.costmap`; its score is

    log p(x_T | S, Θ) − Σ_t cost(x_{t−1} → x_t),

what the spoken words S say of where the path ends (:mod:`~spcoa_jax.navigate.plan`) less what
it costs to get there. The recursion m_t(x) = max_{x'} m_{t−1}(x') − cost(x' → x) is a
``lax.scan`` over T of a max over the shifted messages (one per move), with the argmax kept as
a back-pointer [T, H, W] (uint8); the goal term enters once, at the end, so one forward pass
serves any number of commands from the same start (:func:`viterbi` takes them batched). A
diagonal step must not cut the corner of an obstacle: both cells it passes beside are free.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from spcoa_jax.navigate.costmap import NavGrid

MOVES = {
    4: ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)),
    8: ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)),
}
"""Connectivity -> the moves (d_row, d_col) of one step; the first is staying."""


def move_log_weights(nav: NavGrid, connectivity: int = 8) -> np.ndarray:
    """float32 [D, H, W]: minus the cost of arriving in each cell by each move (−inf where the
    move is not allowed: into a cell that is not free, or past an obstacle's corner)."""
    free = nav.free
    h, w = free.shape
    padded = np.pad(free, 1, constant_values=False)
    beside = lambda dr, dc: padded[1 - dr: 1 - dr + h, 1 - dc: 1 - dc + w]  # free[r-dr, c-dc]
    out = []
    for dr, dc in MOVES[connectivity]:
        length = float(np.hypot(dr, dc)) * nav.resolution
        ok = free & (beside(dr, 0) if dr and dc else True) & (beside(0, dc) if dr and dc else True)
        out.append(np.where(ok, -nav.travel * length * nav.inflate, -np.inf))
    return np.stack(out).astype(np.float32)


def _shift(m, dr: int, dc: int):
    """out[r, c] = m[r − dr, c − dc] (−inf off the grid): the message of the cell a move comes from."""
    h, w = m.shape
    padded = jnp.pad(m, 1, constant_values=-jnp.inf)
    return padded[1 - dr: 1 - dr + h, 1 - dc: 1 - dc + w]


def forward(log_move, start, horizon: int, connectivity: int = 8):
    """(m_T [H, W], back-pointers [T, H, W] uint8) from ``start`` (row, col) over ``horizon`` steps:
    m_T(x) is the best score of reaching x in exactly T steps (staying is a move)."""
    moves = MOVES[connectivity]
    h, w = log_move.shape[1:]
    m0 = jnp.full((h, w), -jnp.inf, jnp.float32).at[start[0], start[1]].set(0.0)

    def step(m, _):
        cand = jnp.stack([_shift(m, dr, dc) for dr, dc in moves]) + log_move
        return jnp.max(cand, axis=0), jnp.argmax(cand, axis=0).astype(jnp.uint8)

    return jax.lax.scan(step, m0, None, length=horizon)


def backtrack(back, end, connectivity: int = 8):
    """int32 [T + 1, 2] the cells (row, col) of the path that ends at ``end``, start first."""
    moves = jnp.asarray(MOVES[connectivity], jnp.int32)

    def step(rc, back_t):
        prev = rc - moves[back_t[rc[0], rc[1]]]
        return prev, rc

    first, path = jax.lax.scan(step, jnp.asarray(end, jnp.int32), back, reverse=True)
    return jnp.concatenate([first[None], path])


class Paths(NamedTuple):
    """Per command g: its path's cells [G, T + 1, 2] (row, col), its score [G] (the goal's log
    density at the end less the path's cost, nats) and the cost alone [G]."""

    cells: jax.Array
    score: jax.Array
    cost: jax.Array


def viterbi(log_move, start, log_goal, horizon: int, connectivity: int = 8) -> Paths:
    """The best path of ``horizon`` steps from ``start`` for each command's goal log-density
    ``log_goal [G, H, W]`` (−inf where a path may not end): one forward pass for all of them."""
    m_T, back = forward(log_move, start, horizon, connectivity)
    total = m_T[None] + log_goal
    flat = jnp.argmax(total.reshape(total.shape[0], -1), axis=1)
    ends = jnp.stack(jnp.divmod(flat, m_T.shape[1]), -1)
    cells = jax.vmap(lambda e: backtrack(back, e, connectivity))(ends)
    score = total.reshape(total.shape[0], -1)[jnp.arange(flat.size), flat]
    return Paths(cells, score, -m_T.ravel()[flat])


viterbi_jit = jax.jit(viterbi, static_argnums=(3, 4))
""":func:`viterbi` compiled per (map shape, number of commands, horizon, connectivity)."""
