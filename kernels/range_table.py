"""Ray-cast lookup table: the expected range from every cell centre in every heading bin,
computed once per map, so that a range model's z* costs one gather instead of a ray cast.

This is the lookup-table method of fast range libraries: positions snap to the cell centre and
directions to the nearest of K evenly spaced headings, which bounds the error of a range ``r``
by half a cell along the ray plus ``r·π/K`` across it. The table is laid out [cell, heading],
so the beams of one scan, whose headings are neighbours, read neighbouring entries.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from kernels.raycast import cast_rays


class RangeTable(NamedTuple):
    """ranges: [H·W·K] expected ranges (cell-major: entry (row·W + col)·K + k is the range from
    the centre of cell (row, col) along heading 2πk/K); origin_xy [2], inv_res [] as for the
    grid it was cast on; shape: int32 [3] (H, W, K)."""

    ranges: jnp.ndarray
    origin_xy: jnp.ndarray
    inv_res: jnp.ndarray
    shape: jnp.ndarray

    def lookup(self, xy: jnp.ndarray, heading: jnp.ndarray) -> jnp.ndarray:
        """Expected range [...] from world points ``xy[..., 2]`` along world headings
        ``heading[...]`` (radians, any range). Points off the grid read its nearest edge cell."""
        h, w, k = self.shape[0], self.shape[1], self.shape[2]
        col = jnp.clip(jnp.floor((xy[..., 0] - self.origin_xy[0]) * self.inv_res).astype(jnp.int32), 0, w - 1)
        row = jnp.clip(jnp.floor((xy[..., 1] - self.origin_xy[1]) * self.inv_res).astype(jnp.int32), 0, h - 1)
        # nearest bin; the mod folds any heading (and the bin at 2π) into [0, K)
        bin_ = jnp.round(heading * (k / (2 * jnp.pi))).astype(jnp.int32) % k
        return self.ranges[(row * w + col) * k + bin_].astype(jnp.float32)


def range_table(dist_table: jnp.ndarray, origin_xy: jnp.ndarray, resolution, headings: int,
                max_range, cells=None, dtype=jnp.float16, batch_headings: int = 8) -> RangeTable:
    """Cast K = ``headings`` rays from the centre of every cell of a padded distance table.

    Args:
      dist_table: [H+2, W+2] as :func:`kernels.raycast.cast_rays` takes it (its border says how
        the outside of the map behaves).
      origin_xy: [2] world position of the lower-left corner of cell [0, 0]; resolution: [].
      headings: K, the number of heading bins over the full circle.
      max_range: the cap of every range.
      cells: optional bool [H, W] (concrete): cast only from these cells, the others read 0 (on
        a building map most cells are walls or unknown, which no pose of interest stands on).
      dtype: storage type; float16 keeps ranges of a few metres to a millimetre at a quarter of
        float32's memory traffic.
      batch_headings: headings cast together (one ``while_loop`` runs until its slowest ray).
    Returns:
      :class:`RangeTable`.
    """
    h, w = dist_table.shape[0] - 2, dist_table.shape[1] - 2
    index = np.arange(h * w) if cells is None else np.flatnonzero(np.asarray(cells).reshape(-1))
    rows, cols = np.divmod(index, w)
    centres = (np.stack([cols, rows], -1).astype(np.float32) + 0.5) * np.float32(resolution)
    centres = jnp.asarray(centres) + jnp.asarray(origin_xy, jnp.float32)
    angles = jnp.arange(headings, dtype=jnp.float32) * (2 * jnp.pi / headings)

    def cast(angle):
        direction = jnp.broadcast_to(jnp.stack([jnp.cos(angle), jnp.sin(angle)]), centres.shape)
        return cast_rays(dist_table, origin_xy, resolution, centres, direction, max_range)

    cast_ranges = jax.lax.map(cast, angles, batch_size=batch_headings)  # [K, cells]
    ranges = jnp.zeros((h * w, headings), dtype).at[index].set(cast_ranges.T.astype(dtype))
    return RangeTable(ranges.reshape(-1), jnp.asarray(origin_xy, jnp.float32),
                      jnp.float32(1.0 / resolution), jnp.array([h, w, headings], jnp.int32))

