"""Timing for the benchmarks: the best of repeated calls, apart from the first (compiling)."""

from __future__ import annotations

import time

import jax


def best_seconds(fn, repeats: int) -> tuple[float, float]:
    """The best of ``repeats`` timed calls of ``fn``, and what the first, untimed call took beyond
    one run: its compilation, or its load from the persistent compilation cache."""
    start = time.perf_counter()
    jax.block_until_ready(fn())  # compile and warm up: not timed
    first = time.perf_counter() - start
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - start)
    return best, max(first - best, 0.0)
