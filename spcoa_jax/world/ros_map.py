"""ROS map_server maps: a flat YAML file naming a PGM image, read and written as map_server does.

Pixel semantics follow map_server's image loader: with ``negate`` the pixel value v becomes
``max - v``; then

- ``trinary`` (default): p = (max - v) / max; p > occupied_thresh is occupied (1), p <
  free_thresh is free (0), anything between is unknown.
- ``scale``: as trinary, but between the thresholds the cell keeps the probability map_server
  publishes, (1 + 98 * (p - free) / (occupied - free)) / 100 (truncated to a percentage). PGM has
  no alpha channel, so nothing is unknown in this mode.
- ``raw``: v itself is the occupancy percentage (0..100); any larger value is unknown.

``max`` is the PGM's maxval (255 for 8-bit maps, as map_server assumes). The image's top row is
the highest y, so it is flipped into the grid's row-0-lowest convention; ``origin`` is the pose
of the lower-left pixel. An ``image`` path that does not exist (an absolute path on the machine
that made the map) is looked up by its file name beside the YAML, and the map says so in a note.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import NamedTuple

import numpy as np

from spcoa_jax.atomic import write_atomic
from spcoa_jax.errors import SpcoaError
from spcoa_jax.robot.grid import OccupancyGrid, make_grid

MODES = ("trinary", "scale", "raw")
UNKNOWN_OCCUPANCY = 0.5  # the occupancy stored in unknown cells
_KEY_LINE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\s*:(?:\s+(.*))?$")
_PGM_MAGIC = (b"P5", b"P2")


def _strip_comment(text: str) -> str:
    """Drop a YAML ``#`` comment (one that starts the line or follows a space), outside quotes."""
    quote = None
    for k, ch in enumerate(text):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (k == 0 or text[k - 1].isspace()):
            return text[:k]
    return text


def _scalar(text: str, path, line: int, key: str):
    text = text.strip()
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    if not text:
        raise SpcoaError("expected a value after ':'", path=path, line=line, key=key)
    if text[0] in "[]{}&*!|>%@`" or text.startswith("- "):
        raise SpcoaError(f"unsupported YAML value {text!r} (expected a number, a word or a "
                         f"[a, b, c] list)", path=path, line=line, key=key)
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def parse_map_yaml(path: str | os.PathLike) -> dict[str, tuple[object, int]]:
    """The flat ``key: value`` YAML of a map: ``{key: (value, line)}``.

    Values are numbers, plain or quoted words, or one-line ``[a, b, c]`` lists of scalars;
    comments and blank lines are skipped. Nesting, block lists, multi-line values and duplicate
    keys raise ``SpcoaError`` naming the line.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise SpcoaError(f"cannot read map YAML ({err.strerror})", path=path) from None
    except UnicodeDecodeError:
        raise SpcoaError("map YAML is not UTF-8 text", path=path) from None
    out: dict[str, tuple[object, int]] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        body = _strip_comment(raw).rstrip()
        if not body.strip() or body.strip() in ("---", "..."):
            continue
        match = _KEY_LINE.match(body)
        if match is None:
            raise SpcoaError(f"expected a top-level 'key: value' line, got {raw.strip()!r}",
                             path=path, line=number)
        key, value = match.group(1), (match.group(2) or "").strip()
        if key in out:
            raise SpcoaError(f"duplicate key (first on line {out[key][1]})",
                             path=path, line=number, key=key)
        if value.startswith("["):
            if not value.endswith("]"):
                raise SpcoaError("expected a one-line list '[a, b, c]'", path=path, line=number,
                                 key=key)
            inner = value[1:-1].strip()
            items = [_scalar(v, path, number, key) for v in inner.split(",")] if inner else []
            out[key] = (items, number)
        else:
            out[key] = (_scalar(value, path, number, key), number)
    return out


def _number(entries, key, path, default=None, *, lo=-math.inf, hi=math.inf, what="a number"):
    if key not in entries:
        if default is None:
            raise SpcoaError(f"missing required key (expected {what})", path=path, key=key)
        return float(default)
    value, line = entries[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SpcoaError(f"expected {what}, got {value!r}", path=path, line=line, key=key)
    if not lo <= value <= hi:
        raise SpcoaError(f"expected {what}, got {value!r}", path=path, line=line, key=key)
    return float(value)


def read_pgm(path: str | os.PathLike) -> tuple[np.ndarray, int]:
    """A PGM image (P5 binary 8/16-bit or P2 ascii, ``#`` comments): ``(pixels [H, W], maxval)``.

    Row 0 of ``pixels`` is the image's top row.
    """
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        raise SpcoaError(f"cannot read map image ({err.strerror})", path=path) from None
    if data[:2] not in _PGM_MAGIC:
        raise SpcoaError(f"not a PGM image: magic {data[:2]!r}, expected b'P5' or b'P2' "
                         f"(convert PNG maps with e.g. 'convert map.png map.pgm')", path=path)
    fields, pos = [], 2
    while len(fields) < 3:
        while pos < len(data) and (data[pos:pos + 1].isspace() or data[pos:pos + 1] == b"#"):
            if data[pos:pos + 1] == b"#":
                end = data.find(b"\n", pos)
                pos = len(data) if end < 0 else end
            pos += 1
        start = pos
        while pos < len(data) and not data[pos:pos + 1].isspace() and data[pos:pos + 1] != b"#":
            pos += 1
        token = data[start:pos]
        if not token.isdigit():
            name = ("width", "height", "maxval")[len(fields)]
            raise SpcoaError(f"bad PGM header: expected the {name} as a positive integer, got "
                             f"{token[:20]!r}", path=path)
        fields.append(int(token))
    width, height, maxval = fields
    if width < 1 or height < 1 or not 1 <= maxval <= 65535:
        raise SpcoaError(f"bad PGM header: width {width}, height {height}, maxval {maxval} "
                         f"(expected positive sizes and maxval in 1..65535)", path=path)
    if data[:2] == b"P5":
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        need = width * height * dtype.itemsize
        body = data[pos + 1:pos + 1 + need]  # exactly one whitespace byte ends the header
        if len(body) < need:
            raise SpcoaError(f"truncated PGM pixel data: {len(body)} of {need} bytes "
                             f"({width}x{height}, maxval {maxval})", path=path)
        pixels = np.frombuffer(body, dtype).reshape(height, width)
    else:
        text = re.sub(rb"#[^\n]*", b" ", data[pos:])
        tokens = text.split()
        if len(tokens) != width * height or not all(t.isdigit() for t in tokens):
            raise SpcoaError(f"P2 pixel data: expected {width * height} integers, got "
                             f"{len(tokens)} tokens", path=path)
        pixels = np.array([int(t) for t in tokens], np.int64).reshape(height, width)
    if pixels.max() > maxval:
        raise SpcoaError(f"pixel value {int(pixels.max())} exceeds maxval {maxval}", path=path)
    return pixels.astype(np.int32), maxval


class RosMap(NamedTuple):
    """A map_server map as read: the grid, the image file read, and a note when that file is
    not the one the YAML names."""

    grid: OccupancyGrid
    image: Path
    note: str | None


def read_ros_map(yaml_path: str | os.PathLike) -> OccupancyGrid:
    """Load a ROS map_server map (YAML + PGM) as an ``OccupancyGrid`` (row 0 = lowest y)."""
    return load_ros_map(yaml_path).grid


def _image_path(yaml_path: Path, entries) -> tuple[Path, str | None]:
    """The PGM the YAML names, or the file of that name beside the YAML (with a note)."""
    if "image" not in entries:
        raise SpcoaError("missing required key (expected the image file name)", path=yaml_path,
                         key="image")
    image, image_line = entries["image"]
    if not isinstance(image, str) or not image:
        raise SpcoaError(f"expected an image file name, got {image!r}", path=yaml_path,
                         line=image_line, key="image")
    image_path = yaml_path.parent / image
    if image_path.is_file():
        return image_path, None
    beside = yaml_path.parent / image.replace("\\", "/").rsplit("/", 1)[-1]
    if beside.is_file():
        return beside, (f"{yaml_path}: image '{image}' does not exist; read {beside.name} "
                        f"beside the YAML")
    also = "" if beside == image_path else f" (nor {beside.name} beside the YAML)"
    raise SpcoaError(f"image file not found: {image_path}{also}", path=yaml_path,
                     line=image_line, key="image")


def load_ros_map(yaml_path: str | os.PathLike) -> RosMap:
    """Load a ROS map_server map (YAML + PGM): the grid (row 0 = lowest y), the image read and
    a note if it was found beside the YAML instead of where the YAML says."""
    yaml_path = Path(yaml_path)
    entries = parse_map_yaml(yaml_path)
    image_path, note = _image_path(yaml_path, entries)
    resolution = _number(entries, "resolution", yaml_path, lo=1e-9,
                         what="a positive resolution in metres per cell")
    if "origin" not in entries:
        raise SpcoaError("missing required key (expected [x, y, yaw])", path=yaml_path,
                         key="origin")
    origin, origin_line = entries["origin"]
    if (not isinstance(origin, list) or len(origin) != 3
            or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in origin)):
        raise SpcoaError(f"expected [x, y, yaw] with 3 numbers, got {origin!r}", path=yaml_path,
                         line=origin_line, key="origin")
    negate = _number(entries, "negate", yaml_path, 0, lo=0, hi=1, what="0 or 1")
    if negate not in (0.0, 1.0):
        raise SpcoaError(f"expected 0 or 1, got {negate!r}", path=yaml_path,
                         line=entries["negate"][1], key="negate")
    occupied = _number(entries, "occupied_thresh", yaml_path, 0.65, lo=0, hi=1,
                       what="a probability in [0, 1]")
    free = _number(entries, "free_thresh", yaml_path, 0.196, lo=0, hi=1,
                   what="a probability in [0, 1]")
    if not free < occupied:
        raise SpcoaError(f"free_thresh {free} must be below occupied_thresh {occupied}",
                         path=yaml_path, key="free_thresh")
    mode, mode_line = entries.get("mode", ("trinary", None))
    if mode not in MODES:
        raise SpcoaError(f"unknown mode {mode!r} (expected one of {', '.join(MODES)})",
                         path=yaml_path, line=mode_line, key="mode")

    pixels, maxval = read_pgm(image_path)
    v = np.flipud(pixels).astype(np.float64)
    if negate:
        v = maxval - v
    if mode == "raw":
        unknown = v > 100
        occupancy = np.where(unknown, UNKNOWN_OCCUPANCY, v / 100.0)
    else:
        p = (maxval - v) / maxval
        is_occ, is_free = p > occupied, p < free
        between = ~(is_occ | is_free)
        if mode == "trinary":
            unknown = between
            middle = UNKNOWN_OCCUPANCY
        else:
            unknown = np.zeros(v.shape, bool)
            middle = np.trunc(1 + 98 * (p - free) / (occupied - free)) / 100.0
        occupancy = np.where(is_occ, 1.0, np.where(is_free, 0.0, middle))
    return RosMap(make_grid(occupancy.astype(np.float32), resolution, origin, unknown), image_path,
                  note)


def _format(x: float) -> str:
    """The shortest decimal that reads back as the same float32."""
    return np.format_float_positional(np.float32(x), unique=True, trim="0")


def write_ros_map(grid: OccupancyGrid, yaml_path: str | os.PathLike, image_name: str | None = None,
                  mode: str = "trinary", occupied_thresh: float = 0.65,
                  free_thresh: float = 0.196, negate: bool = False) -> Path:
    """Write ``grid`` as a map_server map: an 8-bit P5 PGM beside ``yaml_path`` and the YAML.

    ``trinary`` writes occupied (occupancy > occupied_thresh) black, free (< free_thresh) white
    and everything else, unknown cells included, mid-grey; reading it back gives the same grid
    for any grid whose known cells are 0 or 1 and whose unknown cells hold 0.5. ``scale`` also
    writes the grey levels in between (unknown cells cannot be stored: PGM has no alpha);
    ``raw`` writes percentages with 255 for unknown. Each file is written to a temporary file
    and renamed into place, so a reader never sees half a map. Returns the YAML path.
    """
    yaml_path = Path(yaml_path)
    if mode not in MODES:
        raise SpcoaError(f"unknown mode {mode!r} (expected one of {', '.join(MODES)})",
                         path=yaml_path, key="mode")
    if not 0.0 < free_thresh < occupied_thresh < 1.0:
        raise SpcoaError(f"expected 0 < free_thresh < occupied_thresh < 1, got {free_thresh}, "
                         f"{occupied_thresh}", path=yaml_path, key="free_thresh")
    image_name = image_name or yaml_path.with_suffix(".pgm").name
    occ = np.asarray(grid.occupancy, np.float64)
    unknown = np.asarray(grid.unknown, bool)
    if mode == "raw":
        pixels = np.where(unknown, 255, np.rint(np.clip(occ, 0, 1) * 100))
    else:
        if mode == "scale" and unknown.any():
            raise SpcoaError("scale mode cannot store unknown cells (PGM has no alpha); use "
                             "trinary or raw", path=yaml_path, key="mode")
        # Mid-grey halfway between the thresholds, so it reads back as unknown whatever they are.
        grey = np.rint(255 * (1 - (free_thresh + occupied_thresh) / 2))
        between = 255 * (1 - occ) if mode == "scale" else grey
        is_occ = ~unknown & (occ > occupied_thresh)
        is_free = ~unknown & (occ < free_thresh)
        pixels = np.where(is_occ, 0, np.where(is_free, 255, np.where(unknown, grey, between)))
        pixels = np.rint(pixels)
    if negate:
        pixels = 255 - pixels
    h, w = occ.shape
    header = f"P5\n# CREATOR: spcoa_jax write_ros_map\n{w} {h}\n255\n".encode("ascii")
    body = np.flipud(pixels).astype(np.uint8).tobytes()
    origin = [float(v) for v in np.asarray(grid.origin)]
    text = (f"image: {image_name}\n"
            f"resolution: {_format(float(grid.resolution))}\n"
            f"origin: [{', '.join(_format(v) for v in origin)}]\n"
            f"negate: {int(bool(negate))}\n"
            f"occupied_thresh: {_format(occupied_thresh)}\n"
            f"free_thresh: {_format(free_thresh)}\n"
            f"mode: {mode}\n")
    write_atomic(yaml_path.parent / image_name, header + body)
    write_atomic(yaml_path, text.encode("utf-8"))
    return yaml_path
