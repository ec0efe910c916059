"""The options every command that reads a laser log shares (``spcoa map``, ``spcoa localize
--log``, ``spcoa calibrate --log``): which scans, which laser or topics, and the log's report."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.logs.laser_log import LaserLog, is_bag, read_log, split_log


def add_log_sources(group) -> None:
    """``--log`` and ``--bag`` in ``group`` (a parser or a mutually exclusive group)."""
    group.add_argument("--log", help="a real robot's laser log: a CARMEN log (plain or .gz) or a "
                                     "ROS 1/2 bag, by what the file is")
    group.add_argument("--bag", help="a ROS 1 bag (.bag) or a ROS 2 bag (its folder, .db3 or "
                                     ".mcap): as --log, refused if it is not a bag")


def log_path(args: argparse.Namespace) -> str | None:
    """The log the command was given (``--log`` or ``--bag``), if any."""
    return getattr(args, "log", None) or getattr(args, "bag", None)


def add_log_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scan-range", metavar="START:STOP[:STEP]",
                        help="use these scans of the log only, a Python slice: ':455' the "
                             "first half of a 910-scan log, '::2' every other scan (a map of "
                             "the even scans to localize the odd ones, '1::2', on)")
    parser.add_argument("--max-range", type=float,
                        help="the scanner's no-return reading in metres (default: the log's "
                             "PARAM, a bag's range_max, else the log's largest reading)")
    parser.add_argument("--laser", choices=["front", "rear"], default="front",
                        help="CARMEN: which laser's scans (default front)")
    parser.add_argument("--scan-topic", help="bag: the sensor_msgs/LaserScan topic (default: "
                                             "the bag's only one)")
    parser.add_argument("--odom-topic", help="bag: the nav_msgs/Odometry topic (default: the "
                                             "bag's only one)")
    parser.add_argument("--map-frame", default="map",
                        help="bag: the tf frame of the reference poses (default map)")
    parser.add_argument("--base-frame", default="base_link",
                        help="bag: the robot's tf frame (default base_link)")


def load_log(args: argparse.Namespace, path: str | None = None) -> LaserLog:
    """The log of ``--log`` or ``--bag`` (or ``path``) with the options, cut to
    ``--scan-range``."""
    path = path or log_path(args)
    if getattr(args, "bag", None) and not is_bag(Path(path)):
        raise SpcoaError("not a ROS bag (expected a .bag, .db3 or .mcap file, or a folder with "
                         "metadata.yaml)", path=path)
    log = read_log(path, max_range=args.max_range, laser=args.laser,
                   scan_topic=args.scan_topic, odom_topic=args.odom_topic,
                   map_frame=args.map_frame, base_frame=args.base_frame)
    if args.scan_range:
        log = split_log(log, *parse_slice(args.scan_range, log.scans))
    return log


def parse_slice(text: str, n: int) -> tuple[int, int, int]:
    """``START:STOP[:STEP]`` (each may be empty or negative, as a Python slice) → (start, stop,
    step) for a log of ``n`` scans; at least 2 scans must remain."""
    parts = text.split(":")
    try:
        if len(parts) not in (2, 3):
            raise ValueError
        start, stop, *step = (int(p) if p.strip() else None for p in parts)
        step = step[0] if step and step[0] is not None else 1
        if step < 1:
            raise ValueError
    except ValueError:
        raise SpcoaError(f"expected START:STOP[:STEP] (whole numbers, STEP ≥ 1, each may be "
                         f"empty), got {text!r}", key="scan-range") from None
    start, stop, step = slice(start, stop, step).indices(n)
    kept = len(range(start, stop, step))
    if kept < 2:
        raise SpcoaError(f"{text!r} leaves {kept} of the log's {n} scans; at least 2 are needed",
                         key="scan-range")
    return start, stop, step


def log_report(log: LaserLog) -> dict:
    """What a command's JSON says of the log it read: where from, how many scans and beams,
    the geometry, its notes, and the extent of its reference poses."""
    pose = log.pose[np.isfinite(log.pose).all(axis=1)]
    extent = (pose[:, :2].max(0) - pose[:, :2].min(0)) if len(pose) else np.zeros(2)
    notes = {k: v for k, v in log.notes.items() if k != "params"}
    return {"log": log.path, "scans": log.scans, "beams": int(log.ranges.shape[1]),
            "max_range_m": round(float(log.max_range), 4), "units": "m",
            "extent_m": [round(float(v), 3) for v in extent], "log_notes": notes}


def read_json(path: str) -> dict:
    """A JSON object from ``path`` (e.g. what 'spcoa calibrate' printed, saved to a file)."""
    try:
        value = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SpcoaError("no such file", path=path) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise SpcoaError(f"not JSON ({err})", path=path) from None
    if not isinstance(value, dict):
        raise SpcoaError("expected a JSON object", path=path)
    return value
