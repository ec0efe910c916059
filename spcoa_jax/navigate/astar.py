"""A* to one goal cell over the same moves and step costs as the Viterbi planner: the cheap
method (SpCoNavi's baseline goes to a goal drawn from the concept; here, the most probable one).

The heuristic, ``travel`` times the octile distance, never exceeds the cost of a step (whose
inflation factor is ≥ 1), so the path found is a cheapest one. One path is one search on the
host: a priority queue has no useful vectorized form, and one search takes milliseconds.
"""

from __future__ import annotations

import heapq

import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.navigate.costmap import NavGrid
from spcoa_jax.navigate.viterbi import MOVES


def _octile(a: tuple[int, int], b: tuple[int, int]) -> float:
    dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
    return max(dr, dc) + (np.sqrt(2.0) - 1.0) * min(dr, dc)


def astar(nav: NavGrid, log_move: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
          connectivity: int = 8) -> tuple[np.ndarray, float]:
    """(cells int32 [n, 2] (row, col) from ``start`` to ``goal``, its cost in nats) of a cheapest
    path; ``log_move`` is :func:`~spcoa_jax.navigate.viterbi.move_log_weights`'s."""
    cost_in = -np.asarray(log_move, np.float64)      # [D, H, W], inf where a move is not allowed
    moves = MOVES[connectivity][1:]                 # staying never helps a search
    h, w = nav.shape
    per_cell = nav.travel * nav.resolution
    best = {start: 0.0}
    came: dict[tuple[int, int], tuple[int, int]] = {}
    queue = [(per_cell * _octile(start, goal), 0.0, start)]
    done = set()
    while queue:
        _, g, cell = heapq.heappop(queue)
        if cell == goal:
            break
        if cell in done:
            continue
        done.add(cell)
        for d, (dr, dc) in enumerate(moves, start=1):
            nxt = (cell[0] + dr, cell[1] + dc)
            if not (0 <= nxt[0] < h and 0 <= nxt[1] < w):
                continue
            step = cost_in[d, nxt[0], nxt[1]]
            if not np.isfinite(step) or g + step >= best.get(nxt, np.inf):
                continue
            best[nxt], came[nxt] = g + step, cell
            heapq.heappush(queue, (g + step + per_cell * _octile(nxt, goal), g + step, nxt))
    if goal not in best:
        raise SpcoaError(f"the goal cell {goal} cannot be reached from the start {start}")
    path = [goal]
    while path[-1] != start:
        path.append(came[path[-1]])
    return np.asarray(path[::-1], np.int32), float(best[goal])
