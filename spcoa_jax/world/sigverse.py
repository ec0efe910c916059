"""SIGVerse's own files in a SpCoDataset folder (SIGVerseV2, all in cm): the CSV map, the robot's
stream (discrete controls, odometry positions, range scans) and the place codes of the teachings.

What each file holds, as decoded from the data, is in docs/datasets.md. The stream has no
heading: :func:`reconstruct_heading` recovers it from the motion, and :func:`interpolate_truth`
builds a pseudo-truth between the teachings, where the dataset's true positions are known.
"""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jnp
import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.robot.grid import OccupancyGrid, make_grid
from spcoa_jax.robot.motion import odometry_increments
from spcoa_jax.robot.sensor import RangeSensor, make_sensor
from spcoa_jax.world.stream import Stream
from spcoa_jax.world.tables import numbered_lines, parse_table, read_table

CM = 0.01
"""Metres per centimetre (SIGVerse files are in cm)."""
STEP_TRANS = 0.05
"""Translation of one ``ut`` translate unit (m), measured."""
STEP_ROT = np.deg2rad(4.95)
"""Rotation of one ``ut`` rotate unit (rad), measured."""
MIN_TRANS = 0.02
"""Displacements below this (m) are rotation-only: in-place jitter is under 6 mm, steps 32 mm+."""
SIGVERSE_V2_BLOCKS = {"ge": 0, "tew": 1, "teb": 2, "hd": 3, "sf": 4, "kt": 5, "dd": 6, "go": 7,
                      "tv": 8}
"""HTW place code -> block of the grouped sentence / label / names files (SIGVerseV2)."""
CSV_MAP = Path("map") / "MAP_bm.csv"
STREAM_DIR = "stream_data"


def sigverse_sensor(beams: int = 64) -> RangeSensor:
    """The estimated SIGVerse range sensor: beams left to right over 50 deg, no return at 2.55 m."""
    return make_sensor(beams, fov=np.deg2rad(50.0), max_range=2.55)._replace(
        angles=jnp.linspace(np.deg2rad(25.0), np.deg2rad(-25.0), beams, dtype=jnp.float32))


def read_csv_map(path: Path, encoding: str | None = None) -> OccupancyGrid:
    """A SIGVerse CSV map (header ``width_y, height_x, cell`` in cm) as an ``OccupancyGrid``."""
    lines = numbered_lines(path, encoding)
    number, first = lines[0] if lines else (1, "")
    try:
        header = np.array(first.rstrip(",").split(","), dtype=np.float64)
    except ValueError:
        header = np.array([])
    if header.shape != (3,) or not (header > 0).all():
        raise SpcoaError(f"expected a header 'width_cm,height_cm,cell_cm', got {first!r}",
                         path=path, line=number)
    cells = parse_table(lines[1:], path)
    width, height, cell = header
    if cells.shape != (round(height / cell), round(width / cell)):
        raise SpcoaError(f"expected {round(height / cell)} rows of {round(width / cell)} cells "
                         f"after the header, got {cells.shape[0]} of {cells.shape[1]}", path=path)
    if not np.isin(cells, (0.0, 0.5, 1.0)).all():
        raise SpcoaError("expected cells 0 (free), 0.5 (unknown) or 1 (occupied)", path=path)
    occupancy = cells.T  # file rows run along x, columns along y; the grid's rows along y
    res = cell * CM
    origin = (-height * CM / 2, -width * CM / 2, 0.0)
    return make_grid(occupancy, res, origin, unknown=occupancy == 0.5)


def reconstruct_heading(xy: np.ndarray, controls: np.ndarray, xy0: np.ndarray) -> np.ndarray:
    """Yaw [T] after each control: the direction of motion on translating steps (reversed when
    backing up), interpolated in time through rotation-only steps around the commanded turns."""
    d = np.diff(np.vstack([xy0[None], xy]), axis=0)
    moving = (np.hypot(d[:, 0], d[:, 1]) > MIN_TRANS) & (controls[:, 1] != 0)
    if not moving.any():
        return STEP_ROT * np.cumsum(controls[:, 0]).astype(np.float64)
    commanded = STEP_ROT * np.cumsum(controls[:, 0])
    direction = np.arctan2(d[:, 1], d[:, 0]) + np.where(controls[:, 1] < 0, np.pi, 0.0)
    residual = np.unwrap(direction[moving] - commanded[moving])
    t = np.arange(len(xy))
    return commanded + np.interp(t, t[moving], residual)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def read_stream(folder: Path, encoding: str | None = None):
    """``stream_data/<run>_{ut,xt,zt}.csv`` as (controls int8 [T,2], odometry xy [T,2] m,
    ranges [T,B] m); None when the folder has no stream."""
    stream_dir = folder / STREAM_DIR
    runs = sorted(p.name[:-len("_ut.csv")] for p in stream_dir.glob("*_ut.csv"))
    if not runs:
        return None
    if len(runs) > 1:
        raise SpcoaError(f"expected one run, found {', '.join(runs)}", path=stream_dir)
    paths = {k: stream_dir / f"{runs[0]}_{k}.csv" for k in ("ut", "xt", "zt")}
    controls = read_table(paths["ut"], encoding=encoding)
    xy = read_table(paths["xt"], encoding=encoding)
    ranges = read_table(paths["zt"], encoding=encoding)
    if controls.shape[1] != 2 or not np.isin(controls, (-1.0, 0.0, 1.0)).all():
        raise SpcoaError("expected 2 columns (rotate, translate) of -1, 0 or 1", path=paths["ut"])
    if xy.shape[1] != 2:
        raise SpcoaError(f"expected 2 columns (x, y in cm), got {xy.shape[1]}", path=paths["xt"])
    for key in ("xt", "zt"):
        rows = {"xt": xy, "zt": ranges}[key].shape[0]
        if rows != controls.shape[0]:
            raise SpcoaError(f"expected {controls.shape[0]} rows like {paths['ut'].name}, got "
                             f"{rows}", path=paths[key])
    if (ranges <= 0).any():
        row = int(np.argwhere(ranges <= 0)[0, 0])
        raise SpcoaError("expected positive ranges", path=paths["zt"], line=row + 1)
    return controls.astype(np.int8), xy * CM, ranges * CM


def build_stream(controls: np.ndarray, xy: np.ndarray, ranges: np.ndarray,
                 teach_steps: np.ndarray | None, x_true: np.ndarray | None):
    """Odometry poses [T, 3] and the project's ``Stream`` from the raw stream arrays (metres)."""
    first = controls[0].astype(np.float64)
    # the first control has no earlier position, so take its heading from the next steps
    # and undo it nominally to get the pose before u[0]
    yaw_guess = reconstruct_heading(xy, controls, xy[0])[0]
    xy0 = xy[0] - first[1] * STEP_TRANS * np.array([np.cos(yaw_guess), np.sin(yaw_guess)])
    yaw = reconstruct_heading(xy, controls, xy0)
    yaw0 = yaw[0] - first[0] * STEP_ROT
    odom = np.column_stack([xy, _wrap(yaw)])
    x0 = np.array([*xy0, _wrap(yaw0)])
    u = odometry_increments(np.vstack([x0[None], odom]).astype(np.float32), min_trans=MIN_TRANS)
    truth = odom.copy()
    if x_true is not None and teach_steps is not None:
        truth = interpolate_truth(np.vstack([x0[None], odom]), teach_steps + 1, x_true)
        x0, truth = truth[0], truth[1:]
    stream = Stream(np.asarray(u, np.float32), ranges.astype(np.float32),
                    truth.astype(np.float32), x0.astype(np.float32))
    return odom.astype(np.float32), stream


def interpolate_truth(odom: np.ndarray, known: np.ndarray, x_known: np.ndarray,
                      min_length: float = 0.1) -> np.ndarray:
    """Poses [T, 3] through known positions ``x_known [K, 2]`` at rows ``known [K]`` of the
    odometry poses ``odom [T, 3]``: each stretch of odometry between consecutive known rows
    turned and scaled about its start onto the true displacement (poses and headings alike),
    the first and last transforms extended before and after the known rows.

    Odometry that drifts by a slowly turning heading reaches the second known position along a
    path that is its own, turned; a linearly interpolated correction instead cuts the corner.
    A stretch whose odometry moves less than ``min_length`` (m) has no direction to turn, and
    its correction is interpolated linearly in time instead.
    """
    order = np.argsort(known)
    known, x_known = np.asarray(known)[order], np.asarray(x_known, np.float64)[order]
    odom = np.asarray(odom, np.float64)
    if len(known) < 2:
        shift = x_known[0] - odom[known[0], :2] if len(known) else np.zeros(2)
        return odom + np.array([*shift, 0.0])
    t = np.arange(len(odom))
    # stretch k runs over rows (known[k], known[k+1]]; rows outside take the nearest stretch
    k = np.clip(np.searchsorted(known, t, side="left") - 1, 0, len(known) - 2)
    a, b = known[k], known[k + 1]
    v = odom[known[1:], :2] - odom[known[:-1], :2]
    w = x_known[1:] - x_known[:-1]
    v_c, w_c = v[:, 0] + 1j * v[:, 1], w[:, 0] + 1j * w[:, 1]
    turned = np.abs(v_c) >= min_length
    similarity = np.where(turned, w_c / np.where(turned, v_c, 1.0), 1.0)[k]
    rel = (odom[:, 0] - odom[a, 0]) + 1j * (odom[:, 1] - odom[a, 1])
    frac = np.clip((t - a) / np.maximum(b - a, 1), 0.0, 1.0)
    # linear fallback: the end-point mismatch of the plain shift, spread over the stretch
    miss = (w_c - v_c)[k] * np.where(turned[k], 0.0, frac)
    pos = (x_known[k, 0] + 1j * x_known[k, 1]) + similarity * rel + miss
    yaw = _wrap(odom[:, 2] + np.angle(similarity))
    return np.column_stack([pos.real, pos.imag, yaw])


def align_blocks(codes: tuple[str, ...], n_blocks: int, block_size: int, path: Path) -> np.ndarray:
    """File row (in the grouped files) of each teaching, in teaching order."""
    unknown = sorted(set(codes) - set(SIGVERSE_V2_BLOCKS))
    if unknown:
        raise SpcoaError(f"unknown place codes {unknown} (expected {sorted(SIGVERSE_V2_BLOCKS)})",
                         path=path)
    block = np.array([SIGVERSE_V2_BLOCKS[c] for c in codes])
    if n_blocks != len(SIGVERSE_V2_BLOCKS) or (np.bincount(block, minlength=n_blocks)
                                               != block_size).any():
        raise SpcoaError(f"expected each of the {len(SIGVERSE_V2_BLOCKS)} codes "
                         f"{block_size} times, one block of sentences each", path=path)
    # the k-th teaching at a place takes the k-th sentence of its block
    order = np.argsort(block, kind="stable")
    rank = np.empty(len(block), np.int64)
    rank[order] = np.arange(len(block)) - np.repeat(np.arange(n_blocks) * block_size, block_size)
    return block * block_size + rank


def read_codes(path: Path, n: int, encoding: str | None = None):
    """``test000_HTW.csv``: the place code and the step of each of the ``n`` teachings."""
    entries = numbered_lines(path, encoding)
    if len(entries) != n:
        raise SpcoaError(f"expected {n} lines 'code,step' like the positions, got "
                         f"{len(entries)}", path=path)
    rows = [s.split(",") for _, s in entries]
    for (number, _), c in zip(entries, rows):
        if len(c) != 2 or not c[1].strip().isdigit():
            raise SpcoaError("expected 'code,step' with a whole step", path=path, line=number)
    return tuple(c[0].strip() for c in rows), np.array([int(c[1]) for c in rows])
