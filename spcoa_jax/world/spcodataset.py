"""SpCoDataset loader: the teaching data of a dataset folder in any of its layouts (SIGVerseV2,
CC4F_turtlebot2, albertB), with SIGVerse's map and robot stream, or of files named one by one.

Everything comes back in metres. A layout's unit is fixed (SIGVerse's files are in cm, the
others in m) and can be overridden, and positions whose extent no building has are refused
rather than read in the wrong unit. The layouts, their units and what SIGVerseV2's files hold
are described in docs/datasets.md.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.robot.grid import OccupancyGrid
from spcoa_jax.robot.sensor import RangeSensor
from spcoa_jax.world import sigverse
from spcoa_jax.world.ros_map import load_ros_map
from spcoa_jax.world.stream import Stream
from spcoa_jax.world.tables import numbered_lines, read_table, read_values

POSITIONS = ("Data_position_X_To.csv", "Data_position_Xt.csv")
"""Teaching positions, the first of these present."""
POSITIONS_TRUE = "Correct_position_X_true.csv"
SENTENCES = ("Data_words_jp.csv", "Data_words_morphological_segment_jp.csv",
             "Data_words_phrase_segment_jp.csv")
"""Transcripts, the first of these present (word-segmented before phrase-segmented)."""
LABELS = "Correct_categorize_Ct.csv"
PLACES = "Correct_categorize_it.csv"
NAMES = "Correct_place_names_list_jp.csv"
CODES = "test000_HTW.csv"
UNITS = {"m": 1.0, "cm": sigverse.CM}
"""Metres per unit of a positions file."""
PLAUSIBLE_EXTENT = (0.5, 2000.0)
"""The longer side (m) of the box around a robot's teaching positions lies between these."""


class SpCoData(NamedTuple):
    """One dataset, aligned in teaching-time order (N teachings, T stream steps).

    x: float32 [N, 2], teaching positions x_{T_o} (m) as the dataset gives them.
    x_true: float32 [N, 2] or None, true positions at the teachings (m).
    teach_steps: int32 [N] or None, the stream row t of each teaching (x_{T_o} ~ stream at t).
    sentences: N strings, hiragana words separated by spaces (the utterances behind O_t).
    labels: int32 [N] or None, ground-truth concept index C_t of each teaching (gaps allowed).
    place_names: per label, the romaji names taught for it (alternatives in file order); ()
      for a label no teaching has, and no labels at all without a names file.
    place_codes: N strings or None, the HTW place code of each teaching.
    grid: the occupancy map, or None when the folder has none.
    stream: the robot run (u, z, x_true, x0) or None.
    odom: float32 [T, 3] or None, odometry poses (x, y, yaw) after each control (m, rad).
    controls: int8 [T, 2] or None, the raw discrete controls (rotate, translate).
    sensor: the range sensor of the stream, or None.
    places: int32 [N] or None, the ground-truth teaching place i_t (from the place-index file,
      the HTW codes, or the equal blocks the names file is given by).
    alternatives: per teaching, its transcriptions; the first is ``sentences[t]``.
    units: the unit the positions files were read in, "m" or "cm".
    extent: (width, height) in metres of the box around the teaching positions.
    notes: what the loader had to work around (e.g. a map image found beside its YAML).
    """

    x: np.ndarray
    x_true: np.ndarray | None
    teach_steps: np.ndarray | None
    sentences: tuple[str, ...]
    labels: np.ndarray | None
    place_names: tuple[tuple[str, ...], ...]
    place_codes: tuple[str, ...] | None
    grid: OccupancyGrid | None
    stream: Stream | None
    odom: np.ndarray | None
    controls: np.ndarray | None
    sensor: RangeSensor | None
    places: np.ndarray | None
    alternatives: tuple[tuple[str, ...], ...]
    units: str
    extent: tuple[float, float]
    notes: tuple[str, ...]


class Positions(NamedTuple):
    """A positions file as written: x, y in the file's unit and the step column if any."""

    xy: np.ndarray             # float64 [N, 2]
    steps: np.ndarray | None   # int64 [N], 1-based stream steps
    heading: bool              # the file also has sin, cos of the heading


def read_positions(path: Path, encoding: str | None = None) -> Positions:
    """``x, y`` | ``step, x, y`` | ``x, y, sin, cos`` | ``step, x, y, sin, cos``, separated by
    commas or spaces, after an optional heading line."""
    table = read_table(path, encoding, heading=True)
    cols = table.shape[1]
    if cols not in (2, 3, 4, 5):
        raise SpcoaError(f"expected 2-5 columns (x,y | step,x,y | x,y,sin,cos | "
                         f"step,x,y,sin,cos), got {cols}", path=path, line=1)
    has_step = cols in (3, 5)
    steps = None
    if has_step:
        if (table[:, 0] != np.round(table[:, 0])).any() or (table[:, 0] < 1).any():
            raise SpcoaError("expected whole step numbers >= 1 in column 1", path=path)
        steps = table[:, 0].astype(np.int64)
    return Positions(table[:, 1:3] if has_step else table[:, 0:2], steps, cols in (4, 5))


def check_units(units: str) -> str:
    if units not in UNITS:
        raise SpcoaError(f"expected units 'm' or 'cm', got {units!r}", key="units")
    return units


def layout_units(folder: Path, positions: Positions) -> str:
    """The unit of a folder's layout: cm for SIGVerse's (positions with a step column, or any
    file only it has: the CSV map, the stream, the true positions, the place codes), m for
    every other (CC4F's x y sin cos, albertB's x y)."""
    sigverse_files = (positions.steps is not None
                      or (folder / sigverse.CSV_MAP).is_file()
                      or (folder / sigverse.STREAM_DIR).is_dir()
                      or (folder / POSITIONS_TRUE).is_file() or (folder / CODES).is_file())
    return "cm" if sigverse_files and not positions.heading else "m"


def in_metres(positions: Positions, units: str, path: Path) -> tuple[np.ndarray, tuple]:
    """The positions in metres, float32 [N, 2], and their extent; an implausible extent is an
    error that suggests the other unit when that one would fit."""
    x = (positions.xy * UNITS[units]).astype(np.float32)
    extent = tuple(float(v) for v in x.max(0) - x.min(0))
    lo, hi = PLAUSIBLE_EXTENT
    if not lo <= max(extent) <= hi:
        other = "cm" if units == "m" else "m"
        alt = max(extent) / UNITS[units] * UNITS[other]
        hint = (f"; read in {other} they would span {alt:.4g} m: give units {other!r} "
                f"(--units {other})" if lo <= alt <= hi else
                "; in neither unit do they span a building: check the columns")
        raise SpcoaError(f"the positions read in {units} span {extent[0]:.4g} m x "
                         f"{extent[1]:.4g} m, expected {lo} m to {hi / 1000:g} km{hint}",
                         path=path)
    return x, extent


def read_sentences(path: Path, encoding: str | None = None) -> tuple[tuple[str, ...], ...]:
    """Per utterance its transcriptions, comma-separated on one line (a trailing comma ends
    none); words separated by single spaces."""
    out = []
    for number, line in numbered_lines(path, encoding):
        alts = tuple(" ".join(a.split()) for a in line.split(",") if a.strip())
        if not alts:
            raise SpcoaError("expected a transcript (words separated by spaces)", path=path,
                             line=number)
        out.append(alts)
    return tuple(out)


def read_indices(path: Path, encoding: str | None = None, what: str = "labels") -> np.ndarray:
    """Whole numbers >= 0, int32 [n]: one a line or separated by commas (labels, place indices)."""
    values = read_values(path, encoding)
    if (values != np.round(values)).any() or (values < 0).any():
        raise SpcoaError(f"expected whole {what} >= 0", path=path)
    return values.astype(np.int32)


def read_name_lines(path: Path, encoding: str | None = None) -> list[tuple[str, ...]]:
    """The names file: per line the romaji names of one label, place or block (commas)."""
    lines = []
    for number, line in numbered_lines(path, encoding):
        names = tuple(a.strip() for a in line.split(",") if a.strip())
        if not names:
            raise SpcoaError("expected one or more names separated by commas", path=path,
                             line=number)
        lines.append(names)
    if not lines:
        raise SpcoaError("expected a line of names per label, place or block, the file is empty",
                         path=path)
    return lines


class Naming(NamedTuple):
    """How the lines of a names file map onto the teachings."""

    place_names: tuple[tuple[str, ...], ...]  # per label, the names of its lines merged
    rule: str                                 # "label" | "place" | "block"
    line_of: np.ndarray                       # [N] the names line of each teaching


def assign_names(lines: list[tuple[str, ...]], labels: np.ndarray, places: np.ndarray | None,
                 path: Path) -> Naming:
    """Names per label, per place index or per equal block of teachings: the rule the counts
    fit (where several fit alike, the one that also tells the places apart). No rule fitting,
    or two fitting with different names, is an error naming the counts."""
    n, m, n_labels = len(labels), len(lines), int(labels.max()) + 1
    fits, misfits = {}, []
    if m == n_labels:
        fits["label"] = labels
    else:
        misfits.append(f"one per label ({n_labels})")
    if places is not None:
        if int(places.max()) + 1 == m:  # place indices from 0
            fits["place"] = places
        elif places.min() >= 1 and places.max() == m:  # from 1
            fits["place"] = places - 1
        else:
            misfits.append(f"one per place of {PLACES} (places {places.min()}..{places.max()})")
    if n % m:
        misfits.append(f"one per equal block of teachings ({n} do not split into {m} blocks)")
    else:
        block = np.arange(n) // (n // m)
        mixed = [b for b in range(m) if len(set(labels[block == b].tolist())) > 1]
        if mixed:
            b = mixed[0]
            misfits.append(f"one per equal block of {n // m} teachings of one label (block {b + 1} "
                           f"has labels {sorted(set(labels[block == b].tolist()))})")
        else:
            fits["block"] = block
    if not fits:
        raise SpcoaError(f"labels go up to {n_labels - 1} but there are {m} names lines "
                         f"(expected {', or '.join(misfits)})", path=path)
    named = {rule: _merge(lines, line_of, labels, n_labels) for rule, line_of in fits.items()}
    if len(set(named.values())) > 1:
        rules = " and ".join(f"one per {rule}" for rule in named)
        raise SpcoaError(f"the {m} names lines fit {rules}, which name the labels differently "
                         f"(expected a file that fits one rule only)", path=path)
    rule = next(r for r in ("place", "block", "label") if r in fits)  # the finest places
    return Naming(named[rule], rule, fits[rule])


def _merge(lines, line_of, labels, n_labels) -> tuple[tuple[str, ...], ...]:
    """Per label, the distinct names of the lines of its teachings, in line order."""
    merged: list[list[str]] = [[] for _ in range(n_labels)]
    for line in sorted(set(zip(line_of.tolist(), labels.tolist()))):
        names, label = lines[line[0]], line[1]
        merged[label] += [name for name in names if name not in merged[label]]
    return tuple(tuple(names) for names in merged)


class _Teaching(NamedTuple):
    x: np.ndarray
    steps: np.ndarray | None
    alternatives: tuple[tuple[str, ...], ...]
    labels: np.ndarray | None
    places: np.ndarray | None
    naming: Naming | None
    extent: tuple[float, float]


def _read_teaching(positions: Positions, positions_path: Path, sentences: Path | None,
                   labels: Path | None, names: Path | None, places: Path | None, units: str,
                   encoding: str | None) -> _Teaching:
    x, extent = in_metres(positions, units, positions_path)
    n = len(x)
    # no sentences: the utterances are heard from lattices alone (an empty transcript each)
    alternatives = (read_sentences(sentences, encoding) if sentences is not None
                    else (("",),) * n)
    label_values = None if labels is None else read_indices(labels, encoding)
    place_values = None if places is None else read_indices(places, encoding, "place indices")
    for path, values in ((sentences, alternatives), (labels, label_values),
                         (places, place_values)):
        if values is not None and len(values) != n:
            raise SpcoaError(f"expected {n} entries like {positions_path.name}, got "
                             f"{len(values)}", path=path)
    naming = None
    if names is not None:
        if label_values is None:
            raise SpcoaError("names are given per label: the labels file is needed too",
                             path=names)
        naming = assign_names(read_name_lines(names, encoding), label_values, place_values, names)
    return _Teaching(x, positions.steps, alternatives, label_values, place_values, naming, extent)


def _first_present(folder: Path, names: tuple[str, ...]) -> Path:
    for name in names:
        if (folder / name).is_file():
            return folder / name
    raise SpcoaError(f"required file is missing (expected one of {', '.join(names)})",
                     path=folder / names[0])


def read_map(folder: Path, encoding: str | None = None) -> tuple[OccupancyGrid | None, str | None]:
    """The folder's map and a note: ``map/MAP_bm.csv``, else the one ROS ``map/*.yaml`` (or
    ``*.yaml``); (None, None) when it has none."""
    if (folder / sigverse.CSV_MAP).is_file():
        return sigverse.read_csv_map(folder / sigverse.CSV_MAP, encoding), None
    yamls = sorted((folder / "map").glob("*.yaml")) or sorted(folder.glob("*.yaml"))
    if len(yamls) > 1:
        raise SpcoaError(f"expected {sigverse.CSV_MAP} or one ROS map map/*.yaml, found "
                         f"{', '.join(p.name for p in yamls)}", path=folder)
    if not yamls:
        return None, None
    ros = load_ros_map(yamls[0])
    return ros.grid, ros.note


def load_spcodataset(path: str | os.PathLike, encoding: str | None = None,
                     units: str | None = None) -> SpCoData:
    """Load a SpCoDataset folder in any of its layouts (see docs/datasets.md).

    Args:
      path: the folder holding the positions, sentences, labels and names files.
      encoding: text encoding of every file; default UTF-8, falling back to Shift-JIS.
      units: "m" or "cm", the unit of the positions files; default the layout's own.
    Returns:
      ``SpCoData`` in teaching-time order, metres.
    Raises:
      SpcoaError: a file is missing or malformed, the counts of the files disagree, or the
        positions span no building in their unit (the message names the file and the line).
    """
    folder = Path(path)
    if not folder.is_dir():
        raise SpcoaError("expected a SpCoDataset folder", path=folder)
    positions_path = _first_present(folder, POSITIONS)
    positions = read_positions(positions_path, encoding)
    units = check_units(units) if units else layout_units(folder, positions)
    places_path = folder / PLACES if (folder / PLACES).is_file() else None
    t = _read_teaching(positions, positions_path, _first_present(folder, SENTENCES),
                       folder / LABELS, folder / NAMES, places_path, units, encoding)
    n, steps, alternatives, labels, places = len(t.x), t.steps, t.alternatives, t.labels, t.places

    x_true = None
    if (folder / POSITIONS_TRUE).is_file():
        true = read_positions(folder / POSITIONS_TRUE, encoding)
        if len(true.xy) != n or (steps is not None and true.steps is not None
                                 and (true.steps != steps).any()):
            raise SpcoaError(f"expected the {n} teachings of {positions_path.name} with the same "
                             f"steps", path=folder / POSITIONS_TRUE)
        x_true = (true.xy * UNITS[units]).astype(np.float32)
    place_codes = None
    if (folder / CODES).is_file():
        place_codes, code_steps = sigverse.read_codes(folder / CODES, n, encoding)
        if steps is not None and (code_steps != steps).any():
            raise SpcoaError(f"expected the steps of {positions_path.name}", path=folder / CODES)
        steps = code_steps
        if t.naming.rule == "block":
            blocks = int(t.naming.line_of.max()) + 1
            rows = sigverse.align_blocks(place_codes, blocks, n // blocks, folder / CODES)
            alternatives = tuple(alternatives[r] for r in rows)
            labels = labels[rows]
            places = None if places is None else places[rows]
        if places is None:
            places = np.unique(np.asarray(place_codes), return_inverse=True)[1].astype(np.int32)
    if places is None and t.naming.rule == "block":
        places = t.naming.line_of.astype(np.int32)

    grid, map_note = read_map(folder, encoding)
    raw = sigverse.read_stream(folder, encoding)
    teach_steps = None if steps is None else (steps - 1).astype(np.int32)
    stream = odom = controls = sensor = None
    if raw is not None:
        controls, xy, ranges = raw
        if teach_steps is not None and (teach_steps >= len(controls)).any():
            raise SpcoaError(f"teaching step {int(teach_steps.max()) + 1} is beyond the "
                             f"{len(controls)} stream steps", path=positions_path)
        odom, stream = sigverse.build_stream(controls, xy, ranges, teach_steps, x_true)
        sensor = sigverse.sigverse_sensor(ranges.shape[1])
    return SpCoData(t.x, x_true, teach_steps, tuple(a[0] for a in alternatives), labels,
                    t.naming.place_names, place_codes, grid, stream, odom, controls, sensor,
                    places, alternatives, units, t.extent, (map_note,) if map_note else ())


def load_teaching_files(positions: str | os.PathLike, sentences: str | os.PathLike | None,
                        labels: str | os.PathLike | None = None,
                        names: str | os.PathLike | None = None, *, units: str = "m",
                        encoding: str | None = None) -> SpCoData:
    """Teaching data in no known layout, file by file, in the folder layouts' formats.

    Args:
      positions: ``x, y`` | ``step, x, y`` | ``x, y, sin, cos`` | ``step, x, y, sin, cos``.
      sentences: one utterance a line, words separated by spaces (alternatives by commas);
        None where the utterances come as lattices (``spcoa learn --lattices``).
      labels: the concept label of each utterance (one a line, or comma-separated); without
        them there is nothing to score against.
      names: the place names, a line per label or per equal block of utterances (see
        :func:`assign_names`).
      units: the unit of the positions, "m" or "cm".
      encoding: text encoding of every file; default UTF-8, falling back to Shift-JIS.
    Returns:
      ``SpCoData`` without map, stream or true positions.
    """
    positions_path = Path(positions)
    optional = [None if p is None else Path(p) for p in (sentences, labels, names)]
    t = _read_teaching(read_positions(positions_path, encoding), positions_path, *optional, None,
                       check_units(units), encoding)
    place_names = () if t.naming is None else t.naming.place_names
    places = (t.naming.line_of.astype(np.int32) if t.naming is not None
              and t.naming.rule == "block" else None)
    teach_steps = None if t.steps is None else (t.steps - 1).astype(np.int32)
    return SpCoData(t.x, None, teach_steps, tuple(a[0] for a in t.alternatives), t.labels,
                    place_names, None, None, None, None, None, None, places, t.alternatives,
                    units, t.extent, ())


def load_teaching(data: str | os.PathLike | None = None, *, positions=None, sentences=None,
                  labels=None, names=None, units: str | None = None,
                  encoding: str | None = None, lattices: bool = False) -> SpCoData:
    """A dataset folder (``data``) or explicit files, as a command's options give them; with
    ``lattices`` (the utterances heard from a lattice folder) explicit files need no
    sentences."""
    explicit = {"positions": positions, "sentences": sentences, "labels": labels, "names": names}
    if data is not None:
        given = [k for k, v in explicit.items() if v is not None]
        if given:
            raise SpcoaError(f"a dataset folder or explicit files, not both (got --data and "
                             f"--{given[0]})", key=given[0])
        return load_spcodataset(data, encoding, units)
    for key in ("positions",) if lattices else ("positions", "sentences"):
        if explicit[key] is None:
            raise SpcoaError("explicit files need --positions and --sentences (or --lattices)",
                             key=key)
    return load_teaching_files(positions, sentences, labels, names, units=units or "m",
                               encoding=encoding)


def position_report(data: SpCoData) -> dict:
    """What a command's JSON says of the positions it read: their unit, their extent in
    metres and the loader's notes."""
    out = {"units": data.units, "extent_m": [round(v, 3) for v in data.extent]}
    if data.notes:
        out["notes"] = list(data.notes)
    return out
