"""Occupancy grid mapping from known poses (Probabilistic Robotics table 9.1, the inverse
sensor model by ray tracing), as one ``jax.lax.scan`` over the scans.

Each beam lowers the log-odds of every cell it crosses before its end and raises that of the
cell it ends in; a cell counts once a beam (consecutive samples in one cell are one crossing), so
a beam's weight on a cell does not depend on its angle to the grid. A max-range beam (no return)
clears the free space up to ``trace_range`` without marking an obstacle. Beams are traced to at
most ``trace_range``: the far end of a long beam sweeps wide (0.5° is 17 cm at 20 m) and would
blur the walls it grazes. Cells no beam reached stay unknown.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.robot.grid import OccupancyGrid
from spcoa_jax.robot.sensor import RangeSensor, beam_directions


class MapSettings(NamedTuple):
    """resolution (m a cell); trace_range (m): beams are traced this far at most; l_occ,
    l_free: the inverse sensor model's log-odds for the end cell and the crossed ones (p 0.7 and
    0.4); clamp: |log-odds| cap, so a cell that changes (a door) can change back; margin (m):
    free border around everything the beams reached; free_thresh, occupied_thresh: the map's
    classes as written, map_server's defaults (free: crossed by about four beams more than hit
    it; occupied: one hit more than crossings). Free at 0.45 (one crossing) tracked the same
    and found the robot globally less often, its free space strewn with single rays through
    windows and doors where the uniform start wasted particles (docs/log.md)."""

    resolution: float = 0.05
    trace_range: float = 20.0
    l_occ: float = 0.85
    l_free: float = -0.4
    clamp: float = 10.0
    margin: float = 0.5
    free_thresh: float = 0.196
    occupied_thresh: float = 0.65


class MapCounts(NamedTuple):
    """log_odds [H, W] and visits [H, W] (beams that touched each cell) of a map being built."""

    log_odds: jnp.ndarray
    visits: jnp.ndarray


def map_frame(poses: np.ndarray, ranges: np.ndarray, sensor: RangeSensor,
              settings: MapSettings) -> tuple[np.ndarray, tuple[int, int]]:
    """(origin [3], (H, W)): the box around every beam's traced end, with the margin."""
    finite = np.isfinite(poses).all(axis=1)
    if not finite.any():
        raise SpcoaError("a map needs scans with known poses; this log has none")
    start, direction = beam_directions(sensor, jnp.asarray(poses[finite], jnp.float32))
    reach = np.minimum(ranges[finite], settings.trace_range)[..., None]
    ends = np.asarray(start)[:, None, :] + reach * np.asarray(direction)
    points = np.concatenate([ends.reshape(-1, 2), np.asarray(start)])
    lo = points.min(0) - settings.margin
    hi = points.max(0) + settings.margin
    res = settings.resolution
    lo = np.floor(lo / res) * res  # cells on the resolution's lattice
    cols, rows = np.ceil((hi - lo) / res).astype(int)
    return np.array([lo[0], lo[1], 0.0], np.float32), (int(rows), int(cols))


@partial(jax.jit, static_argnames=("shape", "samples"))
def trace_scans(poses, ranges, sensor: RangeSensor, origin, settings: MapSettings, *,
                shape: tuple[int, int], samples: int) -> MapCounts:
    """Log-odds and visits of the grid ``shape`` at ``origin`` after every scan ``ranges [T, B]``
    taken at ``poses [T, 3]`` (a scan with a NaN pose is left out); ``samples`` points a beam,
    half a cell apart."""
    h, w = shape
    res = settings.resolution
    step = res / 2
    d = (jnp.arange(samples, dtype=jnp.float32) + 0.5) * step

    def cell_index(points):
        col = jnp.floor((points[..., 0] - origin[0]) / res).astype(jnp.int32)
        row = jnp.floor((points[..., 1] - origin[1]) / res).astype(jnp.int32)
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        return jnp.where(inside, row * w + col, h * w)  # h·w: off the map, dropped

    def scan(counts: MapCounts, data):
        x, z = data
        known = jnp.all(jnp.isfinite(x))
        x = jnp.where(known, x, 0.0)
        start, direction = beam_directions(sensor, x)
        reach = jnp.minimum(z, settings.trace_range)
        hit = known & (z < sensor.max_range) & (z <= settings.trace_range)
        points = start[None, None, :] + d[None, :, None] * direction[:, None, :]
        idx = cell_index(points)  # [B, S]
        first = jnp.concatenate([jnp.ones_like(idx[:, :1], bool), idx[:, 1:] != idx[:, :-1]], 1)
        end = cell_index(start + reach[:, None] * direction)  # [B]
        # stop the free run a cell short of the end, so a beam never clears the cell it hit
        crossed = known & first & (d[None, :] < (reach - res)[:, None]) & (idx != end[:, None])
        free_idx = jnp.where(crossed, idx, h * w).reshape(-1)
        hit_idx = jnp.where(hit, end, h * w)
        log_odds = counts.log_odds.at[free_idx].add(settings.l_free, mode="drop")
        log_odds = log_odds.at[hit_idx].add(settings.l_occ, mode="drop")
        visits = counts.visits.at[free_idx].add(1, mode="drop").at[hit_idx].add(1, mode="drop")
        return MapCounts(jnp.clip(log_odds, -settings.clamp, settings.clamp), visits), None

    zero = MapCounts(jnp.zeros(h * w, jnp.float32), jnp.zeros(h * w, jnp.int32))
    counts, _ = jax.lax.scan(scan, zero, (poses, ranges))
    return MapCounts(counts.log_odds.reshape(h, w), counts.visits.reshape(h, w))


def build_map(poses: np.ndarray, ranges: np.ndarray, sensor: RangeSensor,
              settings: MapSettings = MapSettings()) -> OccupancyGrid:
    """The occupancy grid of scans ``ranges [T, B]`` taken at known ``poses [T, 3]``:
    p(occupied) = σ(log-odds), unknown where no beam reached."""
    if settings.resolution <= 0 or settings.trace_range <= 0:
        raise SpcoaError(f"a map needs resolution > 0 and trace_range > 0, got "
                         f"{settings.resolution}, {settings.trace_range}", key="resolution")
    poses = np.asarray(poses, np.float32)
    ranges = np.asarray(ranges, np.float32)
    origin, shape = map_frame(poses, ranges, sensor, settings)
    samples = int(np.ceil(settings.trace_range / (settings.resolution / 2)))
    counts = trace_scans(jnp.asarray(poses), jnp.asarray(ranges), sensor, jnp.asarray(origin),
                         settings._replace(**{k: jnp.float32(v) for k, v in
                                              settings._asdict().items()}), shape=shape,
                         samples=samples)
    return OccupancyGrid(jax.nn.sigmoid(counts.log_odds), counts.visits == 0,
                         jnp.float32(settings.resolution), jnp.asarray(origin))
