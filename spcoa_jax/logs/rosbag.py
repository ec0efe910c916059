"""ROS 1 bags (``.bag``) and ROS 2 bags (a folder with ``metadata.yaml``, or its ``.db3`` or
``.mcap`` storage file), read through the ``rosbags`` library into a :class:`LaserLog`.

The scans come from one ``sensor_msgs/LaserScan`` topic, stamped by their headers; readings
that are no return (NaN, inf, beyond ``range_max`` or short of ``range_min``) become the log's
max range. The odometry is one ``nav_msgs/Odometry`` topic interpolated at the scan stamps. The
reference pose is ``base_frame`` in ``map_frame`` composed along the tf tree (``/tf``,
``/tf_static``), each edge interpolated like the odometry (static edges constant), and the
scanner's offset is the tf from ``base_frame`` to the scans' frame. Topics not read are counted
in the notes, never dropped unsaid.

Bags that embed their message definitions (ROS 1, ROS 2 from Iron on, ``rosbags``' writers) are
decoded with those; older ROS 2 bags with the ROS 2 Humble types.
"""

from __future__ import annotations

import os
from collections import deque
from pathlib import Path
from typing import NamedTuple

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag1 import ReaderError as Ros1ReaderError
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.typesys import Stores, get_typestore

from spcoa_jax.errors import SpcoaError
from spcoa_jax.logs.laser_log import LaserLog, wrap

LASER_SCAN = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_TOPICS = ("/tf", "/tf_static")
BAG_ERRORS = (AnyReaderError, Ros1ReaderError, Ros2ReaderError, OSError)
BEFORE_ALL = np.array([-np.inf])  # a time before every stamp: each edge's first value


class _ScanMsg(NamedTuple):
    time: float
    ranges: np.ndarray
    range_min: float
    range_max: float
    angle_min: float
    angle_increment: float
    frame: str


class _Scans(NamedTuple):
    """The scan topic: stamps [T] float64, raw ranges [T, B] float32, each scan's valid
    interval [T], and the first scan's beam geometry and frame."""

    time: np.ndarray
    ranges: np.ndarray
    range_min: np.ndarray
    range_max: np.ndarray
    angle_min: float
    angle_increment: float
    frame: str


class _Series(NamedTuple):
    """Planar poses [N, 3] (x, y, yaw) at stamps [N], sorted by stamp."""

    time: np.ndarray
    pose: np.ndarray


class _Step(NamedTuple):
    """One edge of a tf chain: ``parent``→``child``, walked forward or against its direction."""

    parent: str
    child: str
    forward: bool


class _Read(NamedTuple):
    """What was read of a bag: its format, topics {name: (type, count)}, the topics chosen, and
    each read topic's parsed messages."""

    format: str
    topics: dict
    scan_topic: str
    odom_topic: str
    records: dict


def _short(msgtype: str | None) -> str:
    """A type's name without the ``/msg/`` part, so ROS 1 and ROS 2 spellings compare equal."""
    return (msgtype or "").replace("/msg/", "/")


def _listing(topics: dict) -> str:
    return ", ".join(f"{name} ({kind})" for name, (kind, _) in sorted(topics.items())) or "none"


def _pick_topic(topics: dict, msgtype: str, named: str | None, option: str, path) -> str:
    """The topic to read: the one named, else the bag's only topic of ``msgtype``."""
    if named is not None:
        if named not in topics:
            raise SpcoaError(f"no topic {named!r} in the bag; its topics: {_listing(topics)}",
                             path=path)
        if _short(topics[named][0]) != _short(msgtype):
            raise SpcoaError(f"topic {named!r} is a {topics[named][0]}, not a {msgtype}",
                             path=path)
        return named
    found = sorted(t for t, (kind, _) in topics.items() if _short(kind) == _short(msgtype))
    if not found:
        raise SpcoaError(f"no {msgtype} topic in the bag; its topics: {_listing(topics)}",
                         path=path)
    if len(found) > 1:
        raise SpcoaError(f"{len(found)} {msgtype} topics in the bag: {', '.join(found)}; name "
                         f"one with {option}", path=path)
    return found[0]


def _stamp(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _frame(name: str) -> str:
    """A tf frame id without ROS 1's leading slash ("/map" and "map" are one frame)."""
    return name.lstrip("/")


def _yaw(q) -> float:
    """The rotation about z of a quaternion (the planar part of a 3D orientation)."""
    return float(np.arctan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z)))


def _scan_msg(msg) -> _ScanMsg:
    return _ScanMsg(_stamp(msg.header), np.asarray(msg.ranges, np.float32),
                    float(msg.range_min), float(msg.range_max), float(msg.angle_min),
                    float(msg.angle_increment), _frame(msg.header.frame_id))


def _odom_msg(msg) -> tuple:
    p = msg.pose.pose
    return _stamp(msg.header), p.position.x, p.position.y, _yaw(p.orientation)


def _tf_msg(msg) -> list:
    """(parent, child, stamp, x, y, yaw) of each transform in a tf message."""
    return [(_frame(t.header.frame_id), _frame(t.child_frame_id), _stamp(t.header),
             t.transform.translation.x, t.transform.translation.y, _yaw(t.transform.rotation))
            for t in msg.transforms]


def _open(path: Path, scan_topic, odom_topic) -> _Read:
    """Read the scan, odometry and tf topics of the bag (the one pass over its messages)."""
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        topics = {name: (info.msgtype, info.msgcount) for name, info in reader.topics.items()}
        scan_topic = _pick_topic(topics, LASER_SCAN, scan_topic, "scan_topic", path)
        odom_topic = _pick_topic(topics, ODOMETRY, odom_topic, "odom_topic", path)
        parse = {scan_topic: _scan_msg, odom_topic: _odom_msg}
        parse.update({t: _tf_msg for t in TF_TOPICS if t in topics})
        records = {topic: [] for topic in parse}
        wanted = [c for c in reader.connections if c.topic in parse]
        for conn, _, raw in reader.messages(connections=wanted):
            records[conn.topic].append(parse[conn.topic](reader.deserialize(raw, conn.msgtype)))
        fmt = "ROS 2 bag" if reader.is2 else "ROS 1 bag"
    return _Read(fmt, topics, scan_topic, odom_topic, records)


def _scans(records: list, topic: str, path) -> _Scans:
    """Stack the scan messages, each with the first one's beam count."""
    if not records:
        raise SpcoaError(f"scan topic {topic!r} has no messages", path=path)
    counts = np.array([m.ranges.size for m in records])
    bad = np.flatnonzero(counts != counts[0])
    if bad.size:
        i = int(bad[0])
        raise SpcoaError(f"{topic} message {i} (counting from 0, stamped {records[i].time:.6f} s) "
                         f"has {counts[i]} beams, the topic's first message {counts[0]}",
                         path=path)
    first = records[0]
    return _Scans(np.array([m.time for m in records], np.float64),
                  np.stack([m.ranges for m in records]),
                  np.array([m.range_min for m in records]),
                  np.array([m.range_max for m in records]),
                  first.angle_min, first.angle_increment, first.frame)


def _no_returns(scans: _Scans) -> np.ndarray:
    """[T, B] readings that are no return: NaN, inf, or outside the scan's [range_min,
    range_max] (a scanner reports a missed beam as either)."""
    r = scans.ranges
    with np.errstate(invalid="ignore"):
        outside = (r > scans.range_max[:, None]) | (r < scans.range_min[:, None])
    return ~np.isfinite(r) | outside


def _series(rows) -> _Series:
    """Rows (stamp, x, y, yaw) as a series sorted by stamp (stable: equal stamps keep order)."""
    a = np.asarray(rows, np.float64).reshape(-1, 4)
    a = a[np.argsort(a[:, 0], kind="stable")]
    return _Series(a[:, 0], a[:, 1:4])


def _interp(series: _Series, times: np.ndarray) -> np.ndarray:
    """[T, 3] the series at ``times``: linear between stamps, yaw unwrapped first (so a turn
    through ±π does not swing back through 0), clamped to the ends outside the span."""
    yaw = np.unwrap(series.pose[:, 2])
    out = [np.interp(times, series.time, series.pose[:, k]) for k in (0, 1)]
    return np.stack([*out, wrap(np.interp(times, series.time, yaw))], axis=-1)


def _outside(series: _Series, times: np.ndarray) -> np.ndarray:
    return (times < series.time[0]) | (times > series.time[-1])


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """[T, 3] pose b (in a's frame) in a's parent frame."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    return np.stack([a[:, 0] + c * b[:, 0] - s * b[:, 1], a[:, 1] + s * b[:, 0] + c * b[:, 1],
                     wrap(a[:, 2] + b[:, 2])], axis=-1)


def _inverse(a: np.ndarray) -> np.ndarray:
    """[T, 3] the parent frame in the child's (for a tf edge walked against its direction)."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    return np.stack([-c * a[:, 0] - s * a[:, 1], s * a[:, 0] - c * a[:, 1], wrap(-a[:, 2])],
                    axis=-1)


def _tf_edges(records: dict) -> tuple[dict, set]:
    """The tf tree: {(parent, child): series} and the static edges among them. A static edge
    is its latest message (as tf2 keeps it); a dynamic one (``/tf``) wins over a static one."""
    static = {}
    for parent, child, *value in (t for msg in records.get("/tf_static", []) for t in msg):
        static[parent, child] = _series([value])
    dynamic: dict = {}
    for parent, child, *value in (t for msg in records.get("/tf", []) for t in msg):
        dynamic.setdefault((parent, child), []).append(value)
    edges = {**static, **{edge: _series(rows) for edge, rows in dynamic.items()}}
    return edges, set(static) - set(dynamic)


def _chain(edges: dict, source: str, target: str) -> list[_Step] | None:
    """The tf edges from ``source`` to ``target`` (breadth-first over the tree, either
    direction); [] when they are one frame, None when the tree does not join them."""
    links: dict = {}
    for parent, child in edges:
        links.setdefault(parent, []).append((child, _Step(parent, child, True)))
        links.setdefault(child, []).append((parent, _Step(parent, child, False)))
    came: dict = {source: []}
    queue = deque([source])
    while queue:
        frame = queue.popleft()
        if frame == target:
            return came[frame]
        for other, step in links.get(frame, []):
            if other not in came:
                came[other] = came[frame] + [step]
                queue.append(other)
    return None


def _chain_pose(edges: dict, steps: list[_Step], times: np.ndarray) -> np.ndarray:
    """[T, 3] the chain's end frame in its start frame at ``times``, edge after edge."""
    pose = np.zeros((times.size, 3))
    for step in steps:
        edge = _interp(edges[step.parent, step.child], times)
        pose = _compose(pose, edge if step.forward else _inverse(edge))
    return pose


def _chain_frames(source: str, steps: list[_Step]) -> list[str]:
    frames = [source]
    for step in steps:
        frames.append(step.child if step.forward else step.parent)
    return frames


def _reference(edges, static, times, map_frame, base_frame, notes) -> np.ndarray:
    """[T, 3] ``base_frame`` in ``map_frame`` at the scan times, NaN where tf has no chain."""
    steps = _chain(edges, map_frame, base_frame) if edges else None
    if steps is None:
        why = (f"no tf chain from {map_frame} to {base_frame} (tf frames: "
               f"{', '.join(sorted({f for e in edges for f in e}))})" if edges
               else "no /tf or /tf_static messages in the bag")
        notes["reference"] = f"none: {why}"
        return np.full((times.size, 3), np.nan)
    notes["reference"] = "tf " + "→".join(_chain_frames(map_frame, steps))
    moving = [edges[s.parent, s.child] for s in steps if (s.parent, s.child) not in static]
    notes["outside_tf"] = int(np.any([_outside(e, times) for e in moving], axis=0).sum()
                              if moving else 0)
    return _chain_pose(edges, steps, times)


def _offset(edges, base_frame: str, frame: str, notes) -> np.ndarray:
    """(x, y, yaw) of the scanner's frame in ``base_frame``: its static tf (or a dynamic
    one's first value), or zero where tf does not join them."""
    steps = _chain(edges, base_frame, frame)
    if steps is None:
        notes["offset"] = f"(0, 0): no tf from {base_frame} to the scans' frame {frame!r}"
        return np.zeros(3)
    pose = _chain_pose(edges, steps, BEFORE_ALL)[0]
    where = ("tf " + "→".join(_chain_frames(base_frame, steps)) if steps
             else f"the scans' frame is {base_frame}")
    notes["offset"] = f"({pose[0]:g}, {pose[1]:g}), yaw {pose[2]:g} rad: {where}"
    return pose


def _odometry(rows: list, topic: str, times: np.ndarray, path, notes) -> np.ndarray:
    """[T, 3] the odometry at the scan times (clamped to its ends outside its span)."""
    if not rows:
        raise SpcoaError(f"odometry topic {topic!r} has no messages", path=path)
    series = _series(rows)
    notes["odometry"] = f"{topic} interpolated at the scan stamps (linear; yaw unwrapped)"
    notes["outside_odometry"] = int(_outside(series, times).sum())
    return _interp(series, times)


def read_bag(path: str | os.PathLike, *, scan_topic: str | None = None,
             odom_topic: str | None = None, map_frame: str = "map",
             base_frame: str = "base_link", max_range: float | None = None) -> LaserLog:
    """Read a ROS 1 or ROS 2 bag into a :class:`LaserLog`: the scans of ``scan_topic`` (or the
    bag's only LaserScan topic), the odometry of ``odom_topic`` (or its only Odometry topic),
    the tf pose of ``base_frame`` in ``map_frame`` as the reference (NaN without a tf chain);
    ``max_range`` overrides the first scan's ``range_max`` as the no-return reading."""
    path = Path(path)
    try:
        bag = _open(path, scan_topic, odom_topic)
    except BAG_ERRORS as err:
        raise SpcoaError(f"not a readable ROS bag: {err}", path=path) from None
    scans = _scans(bag.records[bag.scan_topic], bag.scan_topic, path)
    read = set(bag.records)
    notes = {"format": bag.format, "scan_topic": bag.scan_topic, "odom_topic": bag.odom_topic,
             "ignored": {t: n for t, (_, n) in bag.topics.items() if t not in read}}
    limit = float(scans.range_max[0]) if max_range is None else float(max_range)
    notes["max_range"] = ("given" if max_range is not None
                          else f"the first scan's range_max ({bag.scan_topic})")
    bad = _no_returns(scans)
    notes["no_returns"] = int(bad.sum())
    ranges = np.where(bad, np.float32(limit), scans.ranges).astype(np.float32)
    odometry = _odometry(bag.records[bag.odom_topic], bag.odom_topic, scans.time, path, notes)
    edges, static = _tf_edges(bag.records)
    pose = _reference(edges, static, scans.time, _frame(map_frame), _frame(base_frame), notes)
    offset = _offset(edges, _frame(base_frame), scans.frame, notes)
    beams = np.arange(scans.ranges.shape[1])
    angles = (scans.angle_min + beams * scans.angle_increment + offset[2]).astype(np.float32)
    return LaserLog(str(path), scans.time, ranges, odometry, pose, angles, limit, offset[:2],
                    float(scans.time[-1] - scans.time[0]), notes)
