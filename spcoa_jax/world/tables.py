"""The dataset's text files: UTF-8 or Shift-JIS text, tables of numbers separated by commas or
spaces, with trailing commas and an optional heading line."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from spcoa_jax.errors import SpcoaError

ENCODINGS = ("utf-8-sig", "cp932")
"""Tried in order when no encoding is given; cp932 is Windows Shift-JIS, as Julius writes it."""


def read_text(path: Path, encoding: str | None = None) -> str:
    """A text file's contents: ``encoding`` if given, else the first of ``ENCODINGS`` that fits;
    text that fits none is an error naming the line of the first byte that did not decode."""
    path = Path(path)
    if not path.is_file():
        raise SpcoaError("required file is missing", path=path)
    data = path.read_bytes()
    for enc in ([encoding] if encoding else ENCODINGS):
        try:
            return data.decode(enc)
        except UnicodeDecodeError as err:
            failure = (enc, err)
        except LookupError:
            raise SpcoaError(f"unknown text encoding {encoding!r}", path=path) from None
    enc, err = failure
    tried = encoding or " or ".join(ENCODINGS)
    raise SpcoaError(f"text is not valid {tried} (byte {err.start} does not decode as {enc})",
                     path=path, line=data[:err.start].count(b"\n") + 1)


def numbered_lines(path: Path, encoding: str | None = None) -> list[tuple[int, str]]:
    """Non-blank lines, stripped, with their 1-based numbers."""
    return [(i, s.strip()) for i, s in enumerate(read_text(path, encoding).splitlines(), 1)
            if s.strip()]


def cells(line: str) -> list[str]:
    """A line's cells: comma-separated if it has a comma (a trailing one ends no cell), else
    separated by spaces."""
    if "," in line:
        return [c.strip() for c in line.rstrip(",").split(",")]
    return line.split()


def read_table(path: Path, encoding: str | None = None, *, heading: bool = False) -> np.ndarray:
    """A rectangular table of finite numbers as float64 [rows, cols]; with ``heading`` a first
    line of words (column names) is skipped."""
    return parse_table(numbered_lines(path, encoding), path, heading=heading)


def parse_table(lines: list[tuple[int, str]], path: Path, *, heading: bool = False) -> np.ndarray:
    if heading and lines and not any(is_number(c) for c in cells(lines[0][1])):
        lines = lines[1:]
    if not lines:
        raise SpcoaError("expected at least one row of numbers, the file is empty", path=path)
    comma = any("," in s for _, s in lines)
    try:
        table = (np.loadtxt([s.rstrip(",") for _, s in lines], delimiter=",", ndmin=2) if comma
                 else np.loadtxt([s for _, s in lines], ndmin=2))
        if np.isfinite(table).all():
            return table
    except ValueError:
        pass
    return _diagnose(lines, path)


def _diagnose(lines: list[tuple[int, str]], path: Path) -> np.ndarray:
    """Row-by-row parse that names the first bad line (the slow path behind ``parse_table``)."""
    rows, width = [], None
    for number, line in lines:
        row = _numbers(cells(line), path, number)
        if width is None:
            width = len(row)
        elif len(row) != width:
            raise SpcoaError(f"expected {width} columns like the first row, got {len(row)}",
                             path=path, line=number)
        rows.append(row)
    return np.stack(rows)


def read_values(path: Path, encoding: str | None = None) -> np.ndarray:
    """Every number of the file in reading order, float64 [n]: one a line, or several a line
    separated by commas or spaces."""
    lines = numbered_lines(path, encoding)
    if not lines:
        raise SpcoaError("expected numbers, the file is empty", path=path)
    return np.concatenate([_numbers(cells(s), path, n) for n, s in lines])


def _numbers(row: list[str], path: Path, line: int) -> np.ndarray:
    bad = next((c for c in row if not is_number(c)), None)
    if bad is not None:
        raise SpcoaError(f"expected a number, got {bad!r}", path=path, line=line)
    values = np.array(row, dtype=np.float64)
    if not np.isfinite(values).all():
        raise SpcoaError("expected finite numbers, got NaN or inf", path=path, line=line)
    return values


def is_number(cell: str) -> bool:
    """Whether ``cell`` reads as a float (the tables' and the CARMEN reader's test)."""
    try:
        float(cell)
    except ValueError:
        return False
    return True
