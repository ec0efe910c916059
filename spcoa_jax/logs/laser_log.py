"""One laser log, whatever file it came from: scans, their times, the odometry pose and the
reference (corrected) pose at each scan, and the scanner's geometry.

A log becomes MCL's :class:`~spcoa_jax.world.stream.Stream` by :func:`log_stream`: step t
moves by the odometry increment from scan t-1 to scan t (none at step 0) and then sees scan t;
the reference poses are the truth the errors are measured against.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.robot.motion import odometry_increments
from spcoa_jax.robot.sensor import RangeSensor
from spcoa_jax.world.stream import Stream


class LaserLog(NamedTuple):
    """A log of T scans of B beams.

    time [T] float64: each scan's time stamp (s); ranges [T, B] float32 (m; ≥ max_range: no
    return); odometry [T, 3]: the wheel odometry pose at each scan (its own frame); pose [T, 3]:
    the reference pose of the robot at each scan (a CARMEN log's corrected pose, a bag's tf
    pose; NaN where the log has none); angles [B]: beam directions from the heading (rad,
    counter-clockwise); max_range: the no-return reading; offset [2]: the scanner in the robot
    frame (m). ``notes`` says where each was read from and what was left out (message kinds
    not needed, the odometry's alignment), so nothing is dropped unsaid.
    """

    path: str
    time: np.ndarray
    ranges: np.ndarray
    odometry: np.ndarray
    pose: np.ndarray
    angles: np.ndarray
    max_range: float
    offset: np.ndarray
    duration_s: float | None
    notes: dict

    @property
    def scans(self) -> int:
        return int(self.ranges.shape[0])


def read_log(path: str | os.PathLike, *, max_range: float | None = None, laser: str = "front",
             scan_topic: str | None = None, odom_topic: str | None = None,
             map_frame: str = "map", base_frame: str = "base_link") -> LaserLog:
    """A ROS 1/2 bag (:func:`is_bag`; its topics and tf frames as named) or else a CARMEN log
    (plain or gzip; its ``laser``); ``max_range`` overrides the log's no-return reading."""
    path = Path(path)
    if not path.exists():
        raise SpcoaError("no such log file or bag", path=path)
    if is_bag(path):
        from spcoa_jax.logs import rosbag  # the rosbags library only when a bag is read

        return rosbag.read_bag(path, scan_topic=scan_topic, odom_topic=odom_topic,
                               map_frame=map_frame, base_frame=base_frame, max_range=max_range)
    from spcoa_jax.logs import carmen

    return carmen.read_carmen(path, laser=laser, max_range=max_range)


def is_bag(path: Path) -> bool:
    """A ROS 1 bag (``.bag``), or a ROS 2 bag: its folder (with ``metadata.yaml``) or its
    storage file (``.db3``, ``.mcap``)."""
    if path.is_dir():
        return (path / "metadata.yaml").exists()
    return path.suffix in (".bag", ".db3", ".mcap")


def log_sensor(log: LaserLog, beam_stride: int = 1) -> RangeSensor:
    """The scanner's geometry, every ``beam_stride``-th beam."""
    return RangeSensor(jnp.asarray(log.angles[::beam_stride], jnp.float32),
                       jnp.float32(log.max_range), jnp.asarray(log.offset, jnp.float32))


MIN_TRANS = 1e-4  # a step moving less (m) is a turn in place: its δrot1 would be noise


def log_stream(log: LaserLog, beam_stride: int = 1) -> Stream:
    """MCL's stream of the log: u[0] = 0 (the run starts at scan 0's reference pose), u[t] the
    odometry increment from scan t-1 to t, z[t] every ``beam_stride``-th beam of scan t."""
    if log.scans < 2:
        raise SpcoaError(f"a log to localize needs at least 2 scans, got {log.scans}",
                         path=log.path)
    u = np.asarray(odometry_increments(np.asarray(log.odometry, np.float32), MIN_TRANS))
    u = np.concatenate([np.zeros((1, 3), np.float32), u])
    pose = np.asarray(log.pose, np.float32)
    return Stream(jnp.asarray(u), jnp.asarray(log.ranges[:, ::beam_stride], jnp.float32),
                  jnp.asarray(pose), jnp.asarray(pose[0]))


def split_log(log: LaserLog, start: int, stop: int | None = None, step: int = 1) -> LaserLog:
    """Scans ``start:stop:step`` of the log: e.g. the second half, localized on a map of the
    first, or the odd scans, localized on a map of the even ones."""
    keep = slice(start, stop, step)
    time = log.time[keep]
    span = float(time.max() - time.min()) if log.duration_s is not None and time.size else None
    return log._replace(time=time, ranges=log.ranges[keep], odometry=log.odometry[keep],
                        pose=log.pose[keep], duration_s=span)


def wrap(a: np.ndarray) -> np.ndarray:
    """Angles to [-π, π), on the host (the log readers' headings)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


def has_reference(log: LaserLog) -> bool:
    """Whether every scan has a reference pose (errors can be measured, a map can be built)."""
    return bool(np.isfinite(log.pose).all())
