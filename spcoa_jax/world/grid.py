"""Occupancy grid maps: the one map type every part of the project shares.

Conventions (ROS map_server): cell ``[row, col]`` with row 0 at the *lowest* y, so
``occupancy[r, c]`` covers x in ``origin_x + c*res .. +res`` and y in ``origin_y + r*res .. +res``.
The origin is the world pose of the lower-left corner of cell ``[0, 0]``; its yaw is kept for
writing maps back but the project only supports yaw 0 in lookups (as map_server's users do).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp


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


def free_mask(grid: OccupancyGrid, occupied_thresh: float = 0.65, free_thresh: float = 0.196):
    """Cells a robot may stand in: known and below the free threshold."""
    del occupied_thresh  # the free set only depends on the free threshold
    return (~grid.unknown) & (grid.occupancy < free_thresh)
