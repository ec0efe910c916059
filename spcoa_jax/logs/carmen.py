"""CARMEN logs (plain or gzip): front/rear laser scans (``FLASER``/``RLASER``,
``ROBOTLASER1``/``ROBOTLASER2``), wheel odometry (``ODOM``) and parameters (``PARAM``).

Every line is checked: a short or non-numeric message is an error naming the file, the line and
the field; kinds not needed here (``NEFF``, ``SYNC``, ``TRUEPOS``, raw lasers …) are counted in
the log's notes, never dropped unsaid. The odometry at a scan is the scan's own odometry field
where the log has one that differs from its pose (a raw CARMEN log), else the last ``ODOM``
message written before the scan. The log's duration is its time stamps' span where they tell
the scans apart (not where they are printed with 6 digits, as in some epoch-stamped logs).
"""

from __future__ import annotations

import gzip
import math
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.logs.laser_log import LaserLog, wrap
from spcoa_jax.world.tables import is_number

LASERS = {"front": ("FLASER", "ROBOTLASER1"), "rear": ("RLASER", "ROBOTLASER2")}
PARAM_PREFIX = {"front": ("front", "frontlaser"), "rear": ("rear", "rearlaser")}
DEFAULT_FOV = math.pi  # CARMEN's FLASER carries no geometry; its lasers were 180° SICKs


class _Scan(NamedTuple):
    line: int
    order: int  # position among all messages (file order)
    ranges: list
    pose: tuple
    odometry: tuple | None  # the scan's own odometry field (FLASER); None for ROBOTLASER
    time: float
    geometry: tuple | None  # ROBOTLASER's (start_angle, fov, resolution, max_range)


def _open_text(path: Path):
    with open(path, "rb") as f:
        magic = f.read(2)
    return gzip.open(path, "rb") if magic == b"\x1f\x8b" else open(path, "rb")


def _numbers(fields, start, stop, path, line, kind):
    try:
        return [float(v) for v in fields[start:stop]]
    except ValueError:
        bad = next(i for i in range(start, stop) if not is_number(fields[i]))
        raise SpcoaError(f"{kind} field {bad} is {fields[bad]!r}, expected a number",
                         path=path, line=line) from None


def _need(fields, n, path, line, kind, what):
    if len(fields) < n:
        raise SpcoaError(f"{kind} has {len(fields)} fields, expected at least {n} ({what}); "
                         "a truncated line?", path=path, line=line)


def _laser_message(fields, path, line, order) -> _Scan:
    kind = fields[0]
    if kind.startswith("ROBOTLASER"):
        _need(fields, 10, path, line, kind, "type, geometry and the beam count")
        start, fov, res, max_range = _numbers(fields, 2, 6, path, line, kind)
        n = _count(fields[8], path, line, kind)
        _need(fields, 10 + n, path, line, kind, f"{n} ranges and the remission count")
        m = _count(fields[9 + n], path, line, kind)
        tail = 10 + n + m
        _need(fields, tail + 12, path, line, kind, "remissions, poses, velocities, time stamp")
        ranges = _numbers(fields, 9, 9 + n, path, line, kind)
        robot = tuple(_numbers(fields, tail + 3, tail + 6, path, line, kind))
        (time,) = _numbers(fields, tail + 11, tail + 12, path, line, kind)
        return _Scan(line, order, ranges, robot, None, time, (start, fov, res, max_range))
    n = _count(fields[1] if len(fields) > 1 else "", path, line, kind)
    _need(fields, 2 + n + 7, path, line, kind, f"{n} ranges, two poses and a time stamp")
    ranges = _numbers(fields, 2, 2 + n, path, line, kind)
    pose = tuple(_numbers(fields, 2 + n, 5 + n, path, line, kind))
    odometry = tuple(_numbers(fields, 5 + n, 8 + n, path, line, kind))
    (time,) = _numbers(fields, 8 + n, 9 + n, path, line, kind)
    return _Scan(line, order, ranges, pose, odometry, time, None)


def _count(text, path, line, kind) -> int:
    if not text.isdigit():
        raise SpcoaError(f"{kind}'s beam count is {text!r}, expected a whole number",
                         path=path, line=line)
    return int(text)


def _parse(path: Path):
    """(scans by kind, odometry messages [(order, time, x, y, θ)], params, ignored counts)."""
    scans: dict[str, list[_Scan]] = {}
    odom, params, ignored = [], {}, {}
    with _open_text(path) as f:
        for line, raw in enumerate(f, 1):
            try:
                text = raw.decode("ascii")
            except UnicodeDecodeError:
                raise SpcoaError("not ASCII text (a CARMEN log is ASCII)", path=path,
                                 line=line) from None
            fields = text.split()
            if not fields or fields[0].startswith("#"):
                continue
            kind = fields[0]
            if kind in ("FLASER", "RLASER", "ROBOTLASER1", "ROBOTLASER2"):
                scans.setdefault(kind, []).append(_laser_message(fields, path, line, line))
            elif kind == "ODOM":
                _need(fields, 8, path, line, kind, "x y θ tv rv accel and a time stamp")
                x, y, th = _numbers(fields, 1, 4, path, line, kind)
                (time,) = _numbers(fields, 7, 8, path, line, kind)
                odom.append((line, time, x, y, th))
            elif kind == "PARAM":
                _need(fields, 3, path, line, kind, "a name and a value")
                params[fields[1]] = (fields[2], line)
            else:
                ignored[kind] = ignored.get(kind, 0) + 1
    return scans, odom, params, ignored


def _param(params, names, path, cast=float):
    for name in names:
        if name in params:
            value, line = params[name]
            try:
                return cast(value), name
            except ValueError:
                raise SpcoaError(f"PARAM {name} is {value!r}, expected a number", path=path,
                                 line=line) from None
    return None, None


def _beam_angles(scans: list[_Scan], laser: str, params, path, notes) -> np.ndarray:
    """The beam directions: a ROBOTLASER's own geometry, else FLASER's n beams spread over the
    PARAM field of view (default 180°) from −fov/2 to +fov/2, checked against the PARAM
    angular resolution where the log has one."""
    n = len(scans[0].ranges)
    if scans[0].geometry is not None:
        start, fov, res, _ = scans[0].geometry
        notes["geometry"] = "the ROBOTLASER messages' own"
        return (start + res * np.arange(n)).astype(np.float32)
    short, long = PARAM_PREFIX[laser]
    fov, fov_name = _param(params, [f"laser_{short}_laser_fov"], path)
    fov = DEFAULT_FOV if fov is None else fov
    res_deg, res_name = _param(params, [f"laser_{short}_laser_resolution"], path)
    if res_deg is not None:
        expected = round(math.degrees(fov) / res_deg) + 1
        if n != expected:
            raise SpcoaError(f"{n} beams a scan, but PARAM {fov_name or 'fov'} = {fov:g} rad and "
                             f"{res_name} = {res_deg:g}° give {expected}", path=path,
                             line=scans[0].line)
    res = _resolution(fov, n)
    notes["geometry"] = (f"{n} beams {math.degrees(res):g}° apart from {-math.degrees(fov) / 2:g}° "
                         f"({'PARAM ' + fov_name if fov_name else 'CARMEN default'} field of view)")
    angles = -fov / 2 + res * np.arange(n) + (0.0 if laser == "front" else math.pi)
    return angles.astype(np.float32)


def _resolution(fov: float, n: int) -> float:
    """The beams' spacing: fov/(n−1) where that is a whole fraction of a degree (361 beams over
    180°: 0.5°), else fov/n (a 180-beam FLASER: 1°, the last beam of 181 not logged). Maps of
    the shared 180-beam logs are sharper so (endpoint-to-wall distance 3.8 against 4.9 cm)."""
    inclusive = math.degrees(fov / max(n - 1, 1))
    if abs(1 / inclusive - round(1 / inclusive)) < 1e-3:
        return fov / (n - 1)
    return fov / n


def _max_range(scans, laser, params, ranges, path, notes, override):
    if override is not None:
        notes["max_range"] = "given"
        return float(override)
    if scans[0].geometry is not None:
        notes["max_range"] = "the ROBOTLASER messages' own"
        return float(scans[0].geometry[3])
    short, long = PARAM_PREFIX[laser]
    value, name = _param(params, [f"robot_{short}_laser_max", f"robot_{long}_max"], path)
    if value is not None:
        notes["max_range"] = f"PARAM {name}"
        return float(value)
    # a scanner saturates at its no-return reading: the log's largest is that value
    notes["max_range"] = "the log's largest reading (no PARAM robot_front_laser_max)"
    return float(ranges.max())


def _odometry(scans: list[_Scan], odom, path, notes) -> np.ndarray:
    own = np.array([s.odometry for s in scans]) if scans[0].odometry is not None else None
    pose = np.array([s.pose for s in scans])
    if own is not None and not np.allclose(own, pose):
        notes["odometry"] = "the scans' own odometry fields"
        return own
    if not odom:
        raise SpcoaError("the log has no ODOM messages and its scans carry no odometry of "
                         "their own (their odometry fields equal their poses)", path=path)
    # The last ODOM written before each scan: loggers write messages as they arrive, and their
    # time stamps jitter (Intel: 4 scans stamped before the scan written ahead of them); this
    # matched the corrected increments better than interpolating at the stamps (docs/log.md).
    notes["odometry"] = "the last ODOM message before each scan"
    odom = np.array(odom, np.float64)
    before = np.searchsorted(odom[:, 0], [s.order for s in scans]) - 1
    out = odom[np.maximum(before, 0), 2:5]
    out[:, 2] = wrap(out[:, 2])
    return out


def _resolved(times: np.ndarray) -> bool:
    """Whether the time stamps tell the scans apart (not printed too coarsely to order them)."""
    return np.unique(times).size >= 0.9 * times.size


def read_carmen(path: str | os.PathLike, laser: str = "front",
                max_range: float | None = None) -> LaserLog:
    """Read the ``laser`` ("front" or "rear") scans of a CARMEN log into a :class:`LaserLog`
    (the reference pose: each scan's pose field; ``max_range`` overrides the log's)."""
    path = Path(path)
    if laser not in LASERS:
        raise SpcoaError(f"laser must be one of {', '.join(LASERS)}, got {laser!r}", path=path)
    scans_by_kind, odom, params, ignored = _parse(path)
    kinds = [k for k in LASERS[laser] if scans_by_kind.get(k)]
    if not kinds:
        raise SpcoaError(f"no {laser} laser scans ({' or '.join(LASERS[laser])} lines) in the "
                         "log", path=path)
    kind = kinds[-1]  # ROBOTLASER carries its own geometry: prefer it where a log has both
    for other in set(scans_by_kind) - {kind}:
        ignored[other] = len(scans_by_kind[other])
    scans = scans_by_kind[kind]
    n = len(scans[0].ranges)
    for s in scans:
        if len(s.ranges) != n:
            raise SpcoaError(f"{kind} has {len(s.ranges)} beams, the log's first {kind} (line "
                             f"{scans[0].line}) {n}", path=path, line=s.line)
    notes = {"format": "CARMEN", "laser": kind, "ignored": ignored,
             "params": {k: v for k, (v, _) in params.items()}}
    ranges = np.array([s.ranges for s in scans], np.float32)
    angles = _beam_angles(scans, laser, params, path, notes)
    limit = _max_range(scans, laser, params, ranges, path, notes, max_range)
    short, long = PARAM_PREFIX[laser]
    offset, _ = _param(params, [f"robot_{long}_offset"], path)
    offset = 0.0 if offset is None else offset
    time = np.array([s.time for s in scans])
    ordered = _resolved(time)
    return LaserLog(str(path), time, ranges, _odometry(scans, odom, path, notes),
                    np.array([s.pose for s in scans]), angles, limit,
                    np.array([offset if laser == "front" else -offset, 0.0]),
                    float(time.max() - time.min()) if ordered else None, notes)
