"""Does the robot go where it is told? Every true place name of a dataset, said from a few start
positions, planned over the learned concepts; a path succeeds where it ends in that place's
teaching region: nearer to one of the place's teaching positions than to any other place's,
and within ``radius`` of it.

Each name is said as written (its learned words read from its syllables) and, with ``noisy``,
as the simulated recognizer hears it (its lattice read with the learned words). The starts are free cells
at least the cost map's clearance from any obstacle, drawn with ``seed``.
"""

from __future__ import annotations

import jax
import numpy as np

from spcoa_jax.concepts.hyper import Theta
from spcoa_jax.errors import SpcoaError
from spcoa_jax.navigate.costmap import NavGrid
from spcoa_jax.navigate.plan import HORIZON, TOLERANCE, plan_paths
from spcoa_jax.speech.reading import text_syllables, word_counts
from spcoa_jax.speech.recognizer import recognize

RADIUS = 1.0
"""Metres from the place's nearest teaching position within which a path's end counts."""


def start_positions(nav: NavGrid, n: int, seed: int = 0) -> np.ndarray:
    """float32 [n, 2]: centres of ``n`` distinct free cells clear of obstacles, drawn with ``seed``."""
    open_cells = np.argwhere(nav.free & (nav.inflate <= 1.0))
    if len(open_cells) < n:
        raise SpcoaError(f"the map has {len(open_cells)} cells clear of obstacles, {n} starts asked")
    pick = np.random.default_rng(seed).choice(len(open_cells), n, replace=False)
    rc = open_cells[np.sort(pick)]
    return nav.centres()[rc[:, 0], rc[:, 1]]


def in_region(end_xy, place: int, x: np.ndarray, labels: np.ndarray, radius: float = RADIUS) -> bool:
    """Whether ``end_xy`` lies in place ``place``'s teaching region (module docstring)."""
    d = np.hypot(*(np.asarray(x) - np.asarray(end_xy)[None]).T)
    nearest = int(np.argmin(d))
    return bool(labels[nearest] == place and d[nearest] <= radius)


def evaluate(theta: Theta, vocab, nav: NavGrid, x, labels, place_names, *, starts: int = 5,
             seed: int = 0, noisy: bool = False, method: str = "viterbi",
             horizon: int | None = HORIZON, radius: float = RADIUS, counts=None,
             tolerance: float = TOLERANCE) -> dict:
    """Success of every (name, start): ``place_names[l]`` the names of label l (romaji),
    ``x [N, 2]``, ``labels [N]`` the teaching positions and their places, ``counts`` the
    vocabulary's corpus counts (:func:`~spcoa_jax.speech.reading.read_words`). Returns the share
    in region, per name and over all, the share of commands in which no learned word was heard,
    the mean path length and planning seconds."""
    commands = [(l, name) for l, names in enumerate(place_names) for name in names]
    if not commands:
        raise SpcoaError("the dataset lists no place names to navigate to", key="names")
    spoken = [text_syllables(name, "place name") for _, name in commands]
    if noisy:  # one recognition per (start, name), reproducible from the seed
        key = jax.random.fold_in(jax.random.key(seed), 1)
        heard = [recognize(jax.random.fold_in(key, s), spoken).lattices for s in range(starts)]
    else:
        heard = [spoken] * starts
    per_name: dict[str, list[bool]] = {name: [] for _, name in commands}
    lengths, seconds, silent, horizons = [], 0.0, 0, []
    for s, start in enumerate(start_positions(nav, starts, seed)):
        O = np.stack([word_counts(h, vocab, counts) for h in heard[s]])
        silent += int(np.sum(O.sum(1) == 0))
        plans, took, used = plan_paths(theta, vocab, nav, start, O, method=method,
                                       horizon=horizon, tolerance=tolerance)
        seconds += took
        horizons.append(used)
        for (place, name), plan in zip(commands, plans):
            per_name[name].append(in_region(plan.path[-1], place, x, labels, radius))
            lengths.append(plan.length_m)
    every = [v for vs in per_name.values() for v in vs]
    return {"in_region": float(np.mean(every)), "paths": len(every),
            "no_word_heard": silent / len(every),
            "per_name": {k: float(np.mean(v)) for k, v in per_name.items()},
            "length_m": float(np.mean(lengths)), "seconds": seconds,
            "starts": starts, "noisy": noisy, "method": method, "horizon": max(horizons) if method == "viterbi" else None,
            "radius_m": radius, "tolerance_m": tolerance}
