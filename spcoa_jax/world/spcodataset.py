"""SpCoDataset loader: teaching data, map and robot stream of one dataset folder, in metres.

What the files of SIGVerseV2 (the paper's Experiment I) hold, worked out from the data:

Map ``map/MAP_bm.csv`` (``MAP_re.csv`` is an identical copy). Header ``width_y, height_x, cell``
in cm (1500, 1000, 4), then 250 rows x 375 cells, each line ending with a comma. A file row is
a world x (row r covers x = -500 cm + 4r ..), a file column a world y (y = -750 cm + 4c ..): the
world origin is the centre of the map. 0 is free, 1 occupied, 0.5 unknown: with this placement
6,660 of the 6,712 stream positions fall on free cells, 38 on occupied ones (each of the seven
other axis-aligned placements puts 100-260 on occupied cells). The grid returned is the
transpose (row = y, lowest first), 0.04 m cells, origin (-5, -7.5, 0).

Teaching data. ``Data_words_jp.csv``, ``Correct_categorize_Ct.csv`` and
``Correct_place_names_list_jp.csv`` are grouped by place: 9 blocks of 10 sentences, one names
line per block (geNkaN, teeburunoatari x 2, hoNdana, sofaamae, "kiqchiN,daidokoro",
"daidokoro,kiqchiN", gomibako, terebimae); labels 0..6 (the two tables share label 1, kitchen
and daidokoro label 4). ``Data_position_X_To.csv``, ``Correct_position_X_true.csv`` and
``test000_HTW.csv`` are in teaching order; the HTW codes abbreviate the place names (ge geNkaN,
tew/teb the two tables, hd hoNdana, sf sofaamae, kt kiqchiN, dd daidokoro, go gomibako,
tv terebimae; each occurs 10 times), which fixes the block of each code, ``SIGVERSE_V2_BLOCKS``.
The k-th teaching at a code gets the k-th sentence of its block. Which table is tew and which
teb is not recoverable (same name, label and sentences), and neither is kt vs dd beyond the
names. An HTW step s is stream row s - 1: ``X_To`` equals ``xst`` at row s - 1 exactly.

Stream ``stream_data/test000_{ut,xt,xst,zt}.csv``, 6,712 rows (cm):

* ``ut`` = (rotate, translate) in {-1, 0, 1}: +1 rotates counter-clockwise, -1 clockwise,
  measured 4.8-4.9 deg per rotating step (best single rate 4.95 deg); translate +1/-1 drives
  5.00 cm forward/backward (median 5.00, 5-95 % 4.84-5.15). Rotation and translation in one
  step rotate first. Rotation-only steps move 0.8 mm (median; 99 % under 6 mm).
* ``xt`` and ``xst`` are the same run: they differ by 0.07 mm median, 7 mm at most (except
  ``xst``'s last row, which is 0, 0) and the difference does not grow, so neither is the
  odometry of the other. Both are *dead-reckoned odometry*, not the truth: against
  ``Correct_position_X_true`` at the 90 teaching steps they are off by 2.6-70 cm (median 22 cm),
  growing with time (correlation 0.68 with the step), and the scans fit the map better at the
  X_true positions (mean inlier fraction 0.36 vs 0.23, see below). So in SIGVerseV2
  ``X_To`` are odometry positions, and the truth exists only at teaching steps.
* No heading is stored. It is the direction of motion on translating steps (backward steps
  reversed) and is interpolated through the rotation-only steps; consecutive forward steps
  differ by 1.2 deg (std).
* ``zt``: 64 ranges in cm, integers 8-255, one trailing comma; 255 (32 % of readings) is no
  return, so max range 2.55 m. Beam geometry from a numpy ray caster on the map: Euclidean
  ranges, beam 0 on the left, about 50 deg field of view (+25 .. -25 deg), sensor at the robot's
  centre. The fit is loose: with the heading free per scan the fraction of beams within 3 cm of
  the cast range is 0.2-0.4 (fields of view 40-50 deg are equally good), because the positions
  are odometry (errors up to 70 cm), the odometry heading is off by several degrees, and the
  map lacks the furniture the sensor sees (table tops). The view from (0.15, 1.0) heading 0,
  facing a wall, matches to a few cm and pins the geometry.

The ``Stream`` built from this: ``u`` the odometry increments of the odometry poses, ``z`` in m,
``x0`` the pose before ``u[0]`` and ``x_true`` the pseudo-truth of :func:`interpolate_truth`:
over each gap between consecutive teachings the odometry's own path (poses and headings) turned
and scaled about its start so that it ends on the next true position; before the first and
after the last teaching the nearest gap's transform carries on (it fixes ``x0``, the start
of tracking). It is exact in position at teaching steps, and its heading there is the
odometry's turned by the gap's rotation.

How far to trust it between teachings: the odometry's error is mostly a slowly drifting
heading. Over each gap the true displacement is the odometry's turned counter-clockwise by
-3.6..4.9 deg (median 0.3) up to step 2,000 and by 3..12 deg (median 6.9) after step 4,500,
consistently from gap to gap, while its length is right (length ratio 0.97-1.05, median
1.000; every gap's odometry moves 0.61 m or more, so the turn is well defined). A turned path
swings the correction back and forth between teachings (up to 55 cm within 110 steps,
4,564 -> 4,675), which a correction interpolated linearly in time (this loader's earlier
pseudo-truth) misses: turning instead moves the pseudo-truth by 3.0 cm on average, 21 cm at
most, and the scans between teachings fit the map better at it (mean per-beam log-likelihood
of the fitted field -0.583 -> -0.551, beam endpoints within the field's 7.6 cm "explained"
distance 0.559 -> 0.572 of the returns; the odometry itself: -1.158, 0.322). What stays
uncertain is the turn's course *within* a gap (taken constant). And the map lacks what the
sensor sees at several teaching places: at the kitchen (kt/dd) the scans at the exact
positions show a flat face 0.45 m in front of the mapped wall (the counter), at the tables a
top over the mapped legs. A clean view pins the beam fan: the first scans face the wall at
x = 2.5 m squarely, and r_b = D / cos(a_b) fits beams 9-58 to 0.26 cm rms (integer readings
allow 0.29) with a 46.7 deg fan centred at -0.3 deg, Euclidean ranges (a pinhole fan, uniform
in tan a, fits equally: 45.5 deg).

Timing of the scans: the scan of row t + 1 fits the pose after control t better than the scan
of row t does (explained fraction 0.598 vs 0.574 over all steps, 0.577 vs 0.494 on
rotation-only steps, where a step turns the fan by 5 deg), so a scan may be taken before its
row's control is carried out. The stream keeps the rows paired as the files give them: MCL on
SIGVerseV2 with the scans moved one row earlier tracked no better (teaching-step error 0.459 vs
0.435 m, 2 seeds, with the sensor and motion calibration of that time).

Other layouts the loader accepts (detected by the files present and their column counts):
positions as ``x, y`` / ``step, x, y`` in cm or ``x, y, sin, cos`` / ``step, x, y, sin, cos`` in
metres; a ROS map (``map/*.yaml`` + PGM) instead of ``MAP_bm.csv``; UTF-8 or Shift-JIS (cp932)
text; no ``test000_HTW.csv`` (the files are then taken to be in the same order), no X_true, no
stream.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.robot.motion import odometry_increments
from spcoa_jax.robot.sensor import RangeSensor, make_sensor
from spcoa_jax.robot.grid import OccupancyGrid, make_grid
from spcoa_jax.world.stream import Stream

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

POSITIONS = "Data_position_X_To.csv"
POSITIONS_TRUE = "Correct_position_X_true.csv"
SENTENCES = "Data_words_jp.csv"
LABELS = "Correct_categorize_Ct.csv"
NAMES = "Correct_place_names_list_jp.csv"
CODES = "test000_HTW.csv"
CSV_MAP = Path("map") / "MAP_bm.csv"


class SpCoData(NamedTuple):
    """One SpCoDataset folder, aligned in teaching-time order (N teachings, T stream steps).

    x: float32 [N, 2], teaching positions x_{T_o} (m) as the dataset gives them.
    x_true: float32 [N, 2] or None, true positions at the teachings (m).
    teach_steps: int32 [N] or None, the stream row t of each teaching (x_{T_o} ~ stream at t).
    sentences: N strings, hiragana words separated by spaces (the utterances behind O_t).
    labels: int32 [N], ground-truth concept index C_t of each teaching.
    place_names: per label, the romaji names taught for it (alternatives in file order).
    place_codes: N strings or None, the HTW place code of each teaching.
    grid: the occupancy map.
    stream: the robot run (u, z, x_true, x0) or None.
    odom: float32 [T, 3] or None, odometry poses (x, y, yaw) after each control (m, rad).
    controls: int8 [T, 2] or None, the raw discrete controls (rotate, translate).
    sensor: the range sensor of the stream, or None.
    """

    x: np.ndarray
    x_true: np.ndarray | None
    teach_steps: np.ndarray | None
    sentences: tuple[str, ...]
    labels: np.ndarray
    place_names: tuple[tuple[str, ...], ...]
    place_codes: tuple[str, ...] | None
    grid: OccupancyGrid
    stream: Stream | None
    odom: np.ndarray | None
    controls: np.ndarray | None
    sensor: RangeSensor | None


def sigverse_sensor(beams: int = 64) -> RangeSensor:
    """The estimated SIGVerse range sensor: beams left to right over 50 deg, no return at 2.55 m."""
    return make_sensor(beams, fov=np.deg2rad(50.0), max_range=2.55)._replace(
        angles=jnp.linspace(np.deg2rad(25.0), np.deg2rad(-25.0), beams, dtype=jnp.float32))


def read_text(path: Path, encoding: str | None = None) -> str:
    """A text file's contents: ``encoding`` if given, else UTF-8, else Shift-JIS (cp932)."""
    if not path.is_file():
        raise SpcoaError("required file is missing", path=path)
    data = path.read_bytes()
    for enc in ([encoding] if encoding else ["utf-8-sig", "cp932"]):
        try:
            return data.decode(enc)
        except UnicodeDecodeError as err:
            failure = err
        except LookupError:
            raise SpcoaError(f"unknown text encoding {encoding!r}", path=path) from None
    raise SpcoaError(f"not decodable as {encoding or 'UTF-8 or Shift-JIS (cp932)'}: {failure}",
                     path=path)


def _lines(path: Path, encoding: str | None) -> list[tuple[int, str]]:
    """Non-blank lines with their 1-based numbers."""
    return [(i, s.strip()) for i, s in enumerate(read_text(path, encoding).splitlines(), 1)
            if s.strip()]


def read_table(path: Path, encoding: str | None = None) -> np.ndarray:
    """A rectangular CSV table of finite numbers as float64 [rows, cols] (trailing commas ok)."""
    return _table(_lines(path, encoding), path)


def _table(lines: list[tuple[int, str]], path: Path) -> np.ndarray:
    if not lines:
        raise SpcoaError("expected at least one row of numbers, the file is empty", path=path)
    try:
        table = np.loadtxt([s.rstrip(",") for _, s in lines], delimiter=",", ndmin=2)
        if np.isfinite(table).all():
            return table
    except ValueError:
        pass
    return _diagnose(lines, path)


def _diagnose(lines: list[tuple[int, str]], path: Path) -> np.ndarray:
    """Row-by-row parse that names the first bad line (the slow path behind ``_table``)."""
    rows, width = [], None
    for number, line in lines:
        cells = line.rstrip(",").split(",")
        try:
            row = np.array(cells, dtype=np.float64)
        except ValueError:
            bad = next(c for c in cells if not _is_number(c))
            raise SpcoaError(f"expected a number, got {bad.strip()!r}", path=path,
                             line=number) from None
        if not np.isfinite(row).all():
            raise SpcoaError("expected finite numbers, got NaN or inf", path=path, line=number)
        if width is None:
            width = len(cells)
        elif len(cells) != width:
            raise SpcoaError(f"expected {width} columns like the first row, got {len(cells)}",
                             path=path, line=number)
        rows.append(row)
    return np.stack(rows)


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def read_positions(path: Path, encoding: str | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Positions [N, 2] in metres and the step column (int [N]) if the layout has one.

    Layouts by column count: 2 ``x, y`` (cm), 3 ``step, x, y`` (cm), 4 ``x, y, sin, cos`` (m),
    5 ``step, x, y, sin, cos`` (m).
    """
    table = read_table(path, encoding=encoding)
    cols = table.shape[1]
    if cols not in (2, 3, 4, 5):
        raise SpcoaError(f"expected 2-5 columns (x,y | step,x,y in cm; x,y,sin,cos | "
                         f"step,x,y,sin,cos in m), got {cols}", path=path, line=1)
    has_step = cols in (3, 5)
    xy = table[:, 1:3] if has_step else table[:, 0:2]
    xy = xy * (CM if cols in (2, 3) else 1.0)
    steps = None
    if has_step:
        if (table[:, 0] != np.round(table[:, 0])).any() or (table[:, 0] < 1).any():
            raise SpcoaError("expected whole step numbers >= 1 in column 1", path=path)
        steps = table[:, 0].astype(np.int64)
    return xy.astype(np.float32), steps


def read_csv_map(path: Path, encoding: str | None = None) -> OccupancyGrid:
    """A SIGVerse CSV map (header ``width_y, height_x, cell`` in cm) as an ``OccupancyGrid``."""
    lines = _lines(path, encoding)
    number, first = lines[0] if lines else (1, "")
    try:
        header = np.array(first.rstrip(",").split(","), dtype=np.float64)
    except ValueError:
        header = np.array([])
    if header.shape != (3,) or not (header > 0).all():
        raise SpcoaError(f"expected a header 'width_cm,height_cm,cell_cm', got {first!r}",
                         path=path, line=number)
    cells = _table(lines[1:], path)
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


def read_map(folder: Path, encoding: str | None = None) -> OccupancyGrid:
    """The folder's map: ``map/MAP_bm.csv``, else the one ROS ``map/*.yaml`` (or ``*.yaml``)."""
    if (folder / CSV_MAP).is_file():
        return read_csv_map(folder / CSV_MAP, encoding)
    yamls = sorted((folder / "map").glob("*.yaml")) or sorted(folder.glob("*.yaml"))
    if len(yamls) != 1:
        found = ", ".join(p.name for p in yamls) or "none"
        raise SpcoaError(f"expected {CSV_MAP} or exactly one ROS map map/*.yaml, found {found}",
                         path=folder)
    from spcoa_jax.world.ros_map import read_ros_map  # another module's format, needed rarely

    return read_ros_map(yamls[0])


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
    stream_dir = folder / "stream_data"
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


def _align(codes: tuple[str, ...], n_blocks: int, block_size: int, path: Path) -> np.ndarray:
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


def read_names(path: Path, labels: np.ndarray, encoding: str | None):
    """Per-label name alternatives, and the label blocks the names lines stand for (or None)."""
    lines = [(n, tuple(a.strip() for a in s.split(",") if a.strip())) for n, s in
             _lines(path, encoding)]
    n_labels = int(labels.max()) + 1
    if len(lines) == n_labels:
        return tuple(names for _, names in lines), None
    size = len(labels) // len(lines) if lines and len(labels) % len(lines) == 0 else 0
    blocks = labels.reshape(len(lines), size) if size else None
    if blocks is None or (blocks != blocks[:, :1]).any():
        raise SpcoaError(f"labels go up to {n_labels - 1} but there are {len(lines)} names lines "
                         f"(expected one per label, or one per equal block of one label)",
                         path=path)
    merged = [[] for _ in range(n_labels)]
    for (_, names), label in zip(lines, blocks[:, 0]):
        merged[label] += [n for n in names if n not in merged[label]]
    if not all(merged):
        missing = [k for k, m in enumerate(merged) if not m]
        raise SpcoaError(f"no names for labels {missing}", path=path)
    return tuple(tuple(m) for m in merged), size


def load_spcodataset(path: str | os.PathLike, encoding: str | None = None) -> SpCoData:
    """Load a SpCoDataset folder (SIGVerseV2 layout or the others, see the module docstring).

    Args:
      path: the folder holding ``Data_position_X_To.csv`` and the other files.
      encoding: text encoding of every file; default UTF-8, falling back to Shift-JIS.
    Returns:
      ``SpCoData`` in teaching-time order, metres.
    Raises:
      SpcoaError: a file is missing or malformed (the message names it and the line).
    """
    folder = Path(path)
    if not folder.is_dir():
        raise SpcoaError("expected a SpCoDataset folder", path=folder)
    x, steps = read_positions(folder / POSITIONS, encoding)
    n = len(x)
    sentences = tuple(" ".join(s.split()) for _, s in _lines(folder / SENTENCES, encoding))
    label_table = read_table(folder / LABELS, encoding=encoding)
    labels = label_table.ravel()
    if (labels != np.round(labels)).any() or (labels < 0).any():
        raise SpcoaError("expected whole labels >= 0", path=folder / LABELS)
    labels = labels.astype(np.int32)
    for name, count in ((SENTENCES, len(sentences)), (LABELS, len(labels))):
        if count != n:
            raise SpcoaError(f"expected {n} entries like {POSITIONS}, got {count}",
                             path=folder / name)
    place_names, block_size = read_names(folder / NAMES, labels, encoding)

    x_true = None
    if (folder / POSITIONS_TRUE).is_file():
        x_true, true_steps = read_positions(folder / POSITIONS_TRUE, encoding)
        if len(x_true) != n or (steps is not None and true_steps is not None
                                and (true_steps != steps).any()):
            raise SpcoaError(f"expected the {n} teachings of {POSITIONS} with the same steps",
                             path=folder / POSITIONS_TRUE)
    place_codes = None
    if (folder / CODES).is_file():
        entries = _lines(folder / CODES, encoding)
        if len(entries) != n:
            raise SpcoaError(f"expected {n} lines 'code,step' like {POSITIONS}, got "
                             f"{len(entries)}", path=folder / CODES)
        cells = [s.split(",") for _, s in entries]
        for (number, _), c in zip(entries, cells):
            if len(c) != 2 or not c[1].strip().isdigit():
                raise SpcoaError("expected 'code,step' with a whole step", path=folder / CODES,
                                 line=number)
        place_codes = tuple(c[0].strip() for c in cells)
        code_steps = np.array([int(c[1]) for c in cells])
        if steps is not None and (code_steps != steps).any():
            raise SpcoaError(f"expected the steps of {POSITIONS}", path=folder / CODES)
        steps = code_steps
        if block_size:
            rows = _align(place_codes, n // block_size, block_size, folder / CODES)
            sentences = tuple(sentences[r] for r in rows)
            labels = labels[rows]

    grid = read_map(folder, encoding)
    raw = read_stream(folder, encoding)
    teach_steps = None if steps is None else (steps - 1).astype(np.int32)
    stream = odom = controls = sensor = None
    if raw is not None:
        controls, xy, ranges = raw
        if teach_steps is not None and (teach_steps >= len(controls)).any():
            raise SpcoaError(f"teaching step {int(teach_steps.max()) + 1} is beyond the "
                             f"{len(controls)} stream steps", path=folder / POSITIONS)
        odom, stream = build_stream(controls, xy, ranges, teach_steps, x_true)
        sensor = sigverse_sensor(ranges.shape[1])
    return SpCoData(x, x_true, teach_steps, sentences, labels, place_names, place_codes, grid,
                    stream, odom, controls, sensor)
