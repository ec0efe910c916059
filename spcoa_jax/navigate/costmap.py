"""The grid a path is planned on: which cells a robot may stand in and what a step into each
costs, from the occupancy map the localizer uses (in its frame and units, metres).

A step's cost, in nats, is ``travel`` per metre moved, inflated near obstacles: a move of
length ℓ into a cell at distance d from the nearest occupied cell costs
``travel · ℓ · (1 + inflation · max(0, 1 − d / clearance))``. The inflation keeps paths off the
walls without closing doorways, which a hard robot radius would do on a coarse map; the
factor is ≥ 1 everywhere, so ``travel`` times the straight-line length is a lower bound of any
path's cost (A*'s heuristic, :mod:`~spcoa_jax.navigate.astar`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.robot.grid import OccupancyGrid, distance_field, free_mask, make_grid

TRAVEL = 0.01
"""Nats per metre travelled: a tie-breaker, small beside the few nats by which the goal density
prefers one place to another, so that a path across a 57 m floor (CC4F) still ends where the
words point rather than at a nearer, less likely place (0.1 lost 16 % of CC4F's names);
it still picks the shorter of two ways there (docs/log.md)."""
INFLATION = 4.0
"""Extra cost factor of a step into a cell touching an obstacle (1 + this at distance 0)."""
CLEARANCE = 0.5
"""Metres from the nearest obstacle beyond which a step costs ``travel`` per metre alone."""


class CostSettings(NamedTuple):
    """How a step is costed (module docstring); the defaults were chosen on SIGVerseV2's map."""

    travel: float = TRAVEL
    inflation: float = INFLATION
    clearance: float = CLEARANCE


class NavGrid(NamedTuple):
    """A planning grid: free [H, W] bool, the cells a path may visit; inflate [H, W] float32,
    the factor ``1 + inflation · max(0, 1 − d / clearance)`` of a step into each cell; and the
    map's resolution (m) and origin (x, y, yaw), as :class:`~spcoa_jax.robot.grid.OccupancyGrid`."""

    free: np.ndarray
    inflate: np.ndarray
    resolution: float
    origin: np.ndarray
    travel: float

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.free.shape)

    def cell(self, xy, what: str = "position") -> tuple[int, int]:
        """The (row, col) of a world point, which must lie in a free cell."""
        rc = np.floor((np.asarray(xy, np.float64)[::-1] - self.origin[1::-1])
                      / self.resolution).astype(int)
        h, w = self.shape
        if not (0 <= rc[0] < h and 0 <= rc[1] < w):
            raise SpcoaError(f"{what} ({xy[0]:.2f}, {xy[1]:.2f}) m is outside the map")
        if not self.free[rc[0], rc[1]]:
            raise SpcoaError(f"{what} ({xy[0]:.2f}, {xy[1]:.2f}) m is not in free space")
        return int(rc[0]), int(rc[1])

    def centres(self) -> np.ndarray:
        """float32 [H, W, 2] world (x, y) of every cell centre."""
        h, w = self.shape
        r, c = np.mgrid[0:h, 0:w]
        return (self.origin[:2] + (np.stack([c, r], -1) + 0.5) * self.resolution).astype(np.float32)


def coarsen(grid: OccupancyGrid, resolution: float) -> OccupancyGrid:
    """``grid`` resampled to cells of ``resolution`` m from the same origin: a coarse cell takes
    the most occupied of the fine cells whose centres it holds, and is unknown only where all
    of them are, so no obstacle is lost (a planner may not cut through a thin wall)."""
    fine = float(grid.resolution)
    if resolution <= 0:
        raise SpcoaError(f"a cell size in metres > 0, got {resolution}", key="resolution")
    if abs(resolution - fine) < 1e-9:
        return grid
    occ, unknown = np.asarray(grid.occupancy), np.asarray(grid.unknown)
    h, w = occ.shape
    rows = ((np.arange(h) + 0.5) * fine // resolution).astype(int)
    cols = ((np.arange(w) + 0.5) * fine // resolution).astype(int)
    H, W = rows[-1] + 1, cols[-1] + 1
    flat = (rows[:, None] * W + cols[None, :]).ravel()
    # an unknown fine cell counts as occupied for the max only where no known cell says more
    out = np.zeros(H * W, np.float32)
    np.maximum.at(out, flat, np.where(unknown, 0.0, occ).ravel())
    known = np.zeros(H * W, bool)
    np.logical_or.at(known, flat, ~unknown.ravel())
    return make_grid(out.reshape(H, W), resolution, np.asarray(grid.origin),
                     unknown=~known.reshape(H, W))


def nav_grid(grid: OccupancyGrid, resolution: float | None = None,
             settings: CostSettings = CostSettings()) -> NavGrid:
    """The planning grid of a map, at its own resolution or ``coarsen``-ed to ``resolution``."""
    if resolution is not None:
        grid = coarsen(grid, resolution)
    free = np.asarray(free_mask(grid))
    if not free.any():
        raise SpcoaError("the map has no free cell to plan a path in", key="map")
    d = np.asarray(distance_field(grid, max_dist=None))
    inflate = 1.0 + settings.inflation * np.clip(1.0 - d / settings.clearance, 0.0, 1.0)
    nav = NavGrid(free, inflate.astype(np.float32), float(grid.resolution),
                  np.asarray(grid.origin, np.float64), float(settings.travel))
    return cropped(nav)


def cropped(nav: NavGrid, margin: int = 1) -> NavGrid:
    """``nav`` cut to the box around its free cells (plus ``margin`` cells), the origin moved
    with it: a path never leaves the free cells, and a map's unknown surroundings (a third of
    CC4F's, two thirds of SIGVerseV2's) would cost every step of the recursion."""
    rows, cols = np.nonzero(nav.free)
    h, w = nav.shape
    r0, r1 = max(rows.min() - margin, 0), min(rows.max() + margin + 1, h)
    c0, c1 = max(cols.min() - margin, 0), min(cols.max() + margin + 1, w)
    origin = nav.origin + np.array([c0, r0, 0.0]) * nav.resolution
    return nav._replace(free=nav.free[r0:r1, c0:c1], inflate=nav.inflate[r0:r1, c0:c1],
                        origin=origin)


def tiled(nav: NavGrid, scale: int) -> NavGrid:
    """``nav`` repeated ``scale`` × ``scale`` times from the same origin (benchmarks)."""
    tile = lambda a: np.tile(a, (scale, scale))
    return nav._replace(free=tile(nav.free), inflate=tile(nav.inflate))
