"""Occupancy grid maps: the one map type every part of the project shares.

Conventions (ROS map_server): cell ``[row, col]`` with row 0 at the *lowest* y, so
``occupancy[r, c]`` covers x in ``origin_x + c*res .. +res`` and y in ``origin_y + r*res .. +res``.
The origin is the world pose of the lower-left corner of cell ``[0, 0]``; its yaw is kept for
writing maps back but the project only supports yaw 0 in lookups (as map_server's users do).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from kernels.distance import edt


class OccupancyGrid(NamedTuple):
    """A PyTree map.

    occupancy: float32 [H, W], probability that a cell is occupied, in [0, 1].
    unknown:   bool [H, W], cells never observed (neither free nor occupied).
    resolution: float32 [], metres per cell.
    origin:    float32 [3], world pose (x, y, yaw) of the lower-left corner of cell [0, 0].
    """

    occupancy: jnp.ndarray
    unknown: jnp.ndarray
    resolution: jnp.ndarray
    origin: jnp.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.occupancy.shape)


def make_grid(occupancy, resolution: float, origin=(0.0, 0.0, 0.0), unknown=None) -> OccupancyGrid:
    """Build a grid from an occupancy array (row 0 = lowest y)."""
    occ = jnp.asarray(occupancy, jnp.float32)
    unk = jnp.zeros(occ.shape, bool) if unknown is None else jnp.asarray(unknown, bool)
    return OccupancyGrid(occ, unk, jnp.float32(resolution), jnp.asarray(origin, jnp.float32))


def world_to_cell(grid: OccupancyGrid, xy: jnp.ndarray) -> jnp.ndarray:
    """Integer cell (row, col) of world points ``xy[..., 2]``; may lie outside the grid."""
    rc = (xy[..., ::-1] - grid.origin[1::-1]) / grid.resolution
    return jnp.floor(rc).astype(jnp.int32)


def cell_to_world(grid: OccupancyGrid, rc: jnp.ndarray) -> jnp.ndarray:
    """World (x, y) of the centres of cells ``rc[..., 2]`` given as (row, col)."""
    return grid.origin[:2] + (rc[..., ::-1].astype(jnp.float32) + 0.5) * grid.resolution


def free_mask(grid: OccupancyGrid, free_thresh: float = 0.196):
    """Cells a robot may stand in: known and below the free threshold."""
    return (~grid.unknown) & (grid.occupancy < free_thresh)


def occupied_mask(grid: OccupancyGrid, occupied_thresh: float = 0.65) -> jnp.ndarray:
    """Cells that block the robot and reflect the beams: known and above the occupied threshold."""
    return (~grid.unknown) & (grid.occupancy > occupied_thresh)


def distance_field(grid: OccupancyGrid, occupied_thresh: float = 0.65,
                   max_dist: float | None = 2.0) -> jnp.ndarray:
    """Metres from each cell centre to the nearest occupied cell centre (float32 [H, W]).

    What the likelihood-field sensor model looks up. Unknown cells do not count as occupied.
    Capped at ``max_dist`` (``None``: no cap) because beyond a few sigma of the hit noise every
    distance scores the same, and the cap keeps a map without obstacles finite.
    """
    d = edt(occupied_mask(grid, occupied_thresh)) * grid.resolution
    return d if max_dist is None else jnp.minimum(d, jnp.float32(max_dist))


def free_cells(grid: OccupancyGrid, free_thresh: float = 0.196) -> np.ndarray:
    """Host-side int32 [F, 2] (row, col) of the free cells, in row-major order."""
    return np.argwhere(np.asarray(free_mask(grid, free_thresh=free_thresh))).astype(np.int32)


def sample_free_poses(key: jax.Array, grid: OccupancyGrid, n: int,
                      free_thresh: float = 0.196) -> jnp.ndarray:
    """``n`` poses (x, y, yaw) uniform over the free area: float32 [n, 3].

    A cell is drawn uniformly among the free ones by inverting the running count of free cells
    (static shapes, so it runs under jit with a traced grid), the position uniformly inside it,
    the yaw uniformly in [-pi, pi). The grid must have at least one free cell.
    """
    k_cell, k_in, k_yaw = jax.random.split(key, 3)
    free = free_mask(grid, free_thresh=free_thresh).ravel()
    count = jnp.cumsum(free, dtype=jnp.int32)
    j = jax.random.randint(k_cell, (n,), 0, count[-1])
    flat = jnp.searchsorted(count, j, side="right").astype(jnp.int32)
    row, col = jnp.divmod(flat, grid.occupancy.shape[1])
    # Kept 0.1 % off the cell edges so float32 rounding never moves a sample into a neighbour.
    inside = jax.random.uniform(k_in, (n, 2), minval=1e-3, maxval=1.0 - 1e-3)
    xy = grid.origin[:2] + (jnp.stack([col, row], -1).astype(jnp.float32) + inside) * grid.resolution
    yaw = jax.random.uniform(k_yaw, (n,), minval=-jnp.pi, maxval=jnp.pi)
    return jnp.concatenate([xy, yaw[:, None]], -1)


STEPS8 = np.array([(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)])
"""The 8 moves (d_row, d_col) of one grid step."""


def hop_counts(trav: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """int32 [P, H, W]: 8-connected steps over the ``trav`` cells [H, W] from each source cell
    (row, col) [P, 2], −1 where unreachable; a diagonal step never cuts a blocked corner. A
    breadth-first search whose frontiers are arrays (host NumPy: one pass a hop)."""
    h, w = trav.shape
    wp = w + 2
    pad = np.pad(trav, 1).ravel()  # a blocked border: neighbour offsets never wrap
    n = pad.size
    offsets = STEPS8[:, 0] * wp + STEPS8[:, 1]
    side_a, side_b = STEPS8[:, 0] * wp, STEPS8[:, 1]  # the two orthogonal cells of a diagonal
    hops = np.full(len(sources) * n, -1, np.int32)
    frontier = np.arange(len(sources)) * n + (sources[:, 0] + 1) * wp + sources[:, 1] + 1
    hops[frontier] = 0
    slot = np.empty(hops.size, np.int64)  # dedups a frontier in linear time (np.unique sorts)
    d = 0
    while frontier.size:
        d += 1
        local = frontier % n
        ok = (pad[(local[:, None] + side_a) % n] & pad[(local[:, None] + side_b) % n]
              & pad[local[:, None] + offsets])
        nxt = (frontier[:, None] + offsets)[ok]
        nxt = nxt[hops[nxt] < 0]
        slot[nxt] = np.arange(len(nxt))
        nxt = nxt[slot[nxt] == np.arange(len(nxt))]
        hops[nxt] = d
        frontier = nxt
    return hops.reshape(len(sources), h + 2, wp)[:, 1:-1, 1:-1]
