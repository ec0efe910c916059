"""ROS 1 and ROS 2 bags read into a LaserLog: bags written here with the rosbags library itself
(a synthetic run of known poses), read back and checked, and the reader's errors."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest
from laser_logs import BagMessages
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2

from spcoa_jax.errors import SpcoaError
from spcoa_jax.logs.laser_log import read_log
from spcoa_jax.logs.rosbag import read_bag

EPOCH_NS = 1_700_000_000 * 10**9
SCAN_NS, ODOM_NS, SCAN_SHIFT_NS = 100_000_000, 50_000_000, 30_000_000  # 10 Hz, 20 Hz, 30 ms
RANGE_MIN, RANGE_MAX = 0.1, 10.0
ANGLE_MIN, ANGLE_INC = -1.2, 2.4 / 29
MAP_TO_ODOM = np.array([2.0, -1.0, 0.4])
LASER = np.array([0.1, 0.0, 0.0])  # base_link → laser


class Run(NamedTuple):
    """What a synthetic bag holds: scan stamps [T] (s), the robot's map poses at them [T, 3],
    its odometry poses at them [T, 3]."""

    time: np.ndarray
    pose: np.ndarray
    odometry: np.ndarray


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def map_pose(s):
    """The robot's pose in the map at s seconds into the run: every component linear in time
    (so interpolating between stamps is exact), its heading turning through ±π in the map
    (0.22 s) and in the odometry frame (1.02 s), each time between the two odometry stamps
    around a scan (so yaw must be unwrapped to interpolate)."""
    s = np.asarray(s, np.float64)
    return np.stack([1.0 + 0.8 * s, -0.5 + 0.3 * s, wrap(3.03 + 0.5 * s)], axis=-1)


def odom_pose(s):
    """The same pose in the odometry frame: map→odom (MAP_TO_ODOM) undone."""
    p = map_pose(s)
    c, si = np.cos(MAP_TO_ODOM[2]), np.sin(MAP_TO_ODOM[2])
    dx, dy = p[..., 0] - MAP_TO_ODOM[0], p[..., 1] - MAP_TO_ODOM[1]
    return np.stack([c * dx + si * dy, -si * dx + c * dy, wrap(p[..., 2] - MAP_TO_ODOM[2])],
                    axis=-1)


def synthetic_scans(scans=20, beams=30):
    """Ranges [T, B] with one inf, one NaN, one beyond range_max and one short of range_min."""
    ranges = np.random.default_rng(0).uniform(0.5, 8.0, (scans, beams)).astype(np.float32)
    ranges[3, 4], ranges[5, 6], ranges[7, 8], ranges[9, 0] = np.inf, np.nan, 12.0, 0.05
    return ranges


def expected_ranges(ranges, max_range=RANGE_MAX):
    bad = ~np.isfinite(ranges) | (ranges > RANGE_MAX) | (ranges < RANGE_MIN)
    return np.where(bad, np.float32(max_range), ranges)


def scan_message(m, ns, ranges):
    """A LaserScan of the synthetic run's geometry."""
    return m.types["sensor_msgs/msg/LaserScan"](
        header=m.header(ns, "laser"), angle_min=ANGLE_MIN,
        angle_max=ANGLE_MIN + ANGLE_INC * (ranges.size - 1), angle_increment=ANGLE_INC,
        time_increment=0.0, scan_time=0.1, range_min=RANGE_MIN, range_max=RANGE_MAX,
        ranges=np.asarray(ranges, np.float32), intensities=np.zeros(0, np.float32))


def write_test_bag(path, scans, *, ros=2, tf=True, tf_type="tf2_msgs/msg/TFMessage",
                   odom_from=0.0, scan_topics=("/scan",), mcap=False, laser=LASER) -> Run:
    """Write a synthetic run to a ROS 1 bag (``ros=1``, a ``.bag`` file) or a ROS 2 bag (a
    folder): ``scans`` (a list of range rows) at 10 Hz stamped 30 ms into each period, on each
    of ``scan_topics``; odometry at 20 Hz from ``odom_from`` s; with ``tf``, map→odom (constant)
    and odom→base_link (the odometry) on /tf and a static base_link→laser (``laser``) on
    /tf_static."""
    m = BagMessages(ros, tf_type)
    writer = Writer1(path) if ros == 1 else Writer2(
        path, version=9, storage_plugin=StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3)
    scan_ns = [EPOCH_NS + k * SCAN_NS + SCAN_SHIFT_NS for k in range(len(scans))]
    odom_ns = [EPOCH_NS + j * ODOM_NS for j in range(2 * len(scans) + 2)
               if j * ODOM_NS >= odom_from * 1e9]
    odom = odom_pose((np.array(odom_ns) - EPOCH_NS) * 1e-9)
    messages = []  # (ns, topic, message)
    messages += [(ns, topic, scan_message(m, ns, r)) for ns, r in zip(scan_ns, scans)
                 for topic in scan_topics]
    messages += [(ns, "/odom", m.odometry(ns, p)) for ns, p in zip(odom_ns, odom)]
    if tf:
        tf_msg = m.types[tf_type]
        mount = m.transform(scan_ns[0], "base_link", "laser", laser)
        messages.append((scan_ns[0], "/tf_static", tf_msg(transforms=[mount])))
        messages += [(ns, "/tf", tf_msg(transforms=[m.transform(ns, "map", "odom", MAP_TO_ODOM),
                                                    m.transform(ns, "odom", "base_link", p)]))
                     for ns, p in zip(odom_ns, odom)]
    kinds = {t: "sensor_msgs/msg/LaserScan" for t in scan_topics}
    kinds.update({"/odom": "nav_msgs/msg/Odometry", "/tf": tf_type, "/tf_static": tf_type})
    with writer:
        conns = {t: writer.add_connection(t, kinds[t], typestore=m.ts)
                 for t in dict.fromkeys(topic for _, topic, _ in messages)}
        for ns, topic, msg in sorted(messages, key=lambda x: x[0]):
            writer.write(conns[topic], ns, m.serialize(msg, kinds[topic]))
    s = (np.array(scan_ns) - EPOCH_NS) * 1e-9
    return Run(np.array(scan_ns) * 1e-9, map_pose(s), odom_pose(np.maximum(s, odom_from)))


def bag_path(tmp_path, ros):
    return tmp_path / ("run.bag" if ros == 1 else "run")


@pytest.mark.parametrize("ros, tf_type, mcap", [
    (1, "tf/msg/tfMessage", False), (1, "tf2_msgs/msg/TFMessage", False),
    (2, "tf2_msgs/msg/TFMessage", False), (2, "tf2_msgs/msg/TFMessage", True)])
def test_bag_read_back(tmp_path, ros, tf_type, mcap):
    scans = synthetic_scans()
    path = bag_path(tmp_path, ros)
    run = write_test_bag(path, list(scans), ros=ros, tf_type=tf_type, mcap=mcap)
    log = read_bag(path)
    assert log.path == str(path) and log.scans == 20
    assert log.ranges.dtype == np.float32 and log.angles.dtype == np.float32
    np.testing.assert_array_equal(log.ranges, expected_ranges(scans))
    assert log.max_range == pytest.approx(RANGE_MAX)
    np.testing.assert_allclose(log.angles, ANGLE_MIN + ANGLE_INC * np.arange(30), atol=1e-6)
    np.testing.assert_allclose(log.time, run.time, rtol=0, atol=1e-6)
    assert log.duration_s == pytest.approx(1.9, abs=1e-6)
    for got, want in ((log.odometry, run.odometry), (log.pose, run.pose)):
        np.testing.assert_allclose(got[:, :2], want[:, :2], atol=1e-4)
        np.testing.assert_allclose(wrap(got[:, 2] - want[:, 2]), 0, atol=1e-4)
    assert np.all((log.pose[:, 2] >= -np.pi) & (log.pose[:, 2] < np.pi))
    np.testing.assert_allclose(log.offset, [0.1, 0.0], atol=1e-9)
    notes = log.notes
    assert notes["format"] == f"ROS {ros} bag"
    assert (notes["scan_topic"], notes["odom_topic"]) == ("/scan", "/odom")
    assert notes["reference"] == "tf map→odom→base_link"
    assert notes["ignored"] == {} and notes["no_returns"] == 4
    assert notes["outside_odometry"] == 0 and "base_link→laser" in notes["offset"]


def test_max_range_given_and_other_topics_counted(tmp_path):
    scans = synthetic_scans()
    write_test_bag(tmp_path / "run", list(scans), scan_topics=("/scan", "/rear"))
    log = read_bag(tmp_path / "run", scan_topic="/rear", max_range=8.5)
    np.testing.assert_array_equal(log.ranges, expected_ranges(scans, 8.5))
    assert log.notes["max_range"] == "given" and log.notes["ignored"] == {"/scan": 20}


def test_laser_yaw_and_chain_walked_backwards(tmp_path):
    write_test_bag(tmp_path / "run", list(synthetic_scans()), laser=np.array([0.1, 0.2, 0.5]))
    log = read_bag(tmp_path / "run")
    np.testing.assert_allclose(log.offset, [0.1, 0.2], atol=1e-9)
    np.testing.assert_allclose(log.angles, ANGLE_MIN + 0.5 + ANGLE_INC * np.arange(30), atol=1e-6)
    # the map in the odometry frame: the map→odom edge walked against its direction
    log = read_bag(tmp_path / "run", map_frame="odom", base_frame="map")
    assert log.notes["reference"] == "tf odom→map"
    c, s = np.cos(MAP_TO_ODOM[2]), np.sin(MAP_TO_ODOM[2])
    x, y = MAP_TO_ODOM[:2]
    np.testing.assert_allclose(log.pose, np.tile([-c * x - s * y, s * x - c * y, -0.4], (20, 1)),
                               atol=1e-9)


@pytest.mark.parametrize("option", ["scan_topic", "odom_topic"])
def test_named_topic_missing(tmp_path, option):
    path = tmp_path / "run.bag"
    write_test_bag(path, list(synthetic_scans()), ros=1)
    with pytest.raises(SpcoaError, match="'/front'") as err:
        read_bag(path, **{option: "/front"})
    message = str(err.value)
    assert str(path) in message
    for topic in ("/scan (sensor_msgs/msg/LaserScan)", "/odom (nav_msgs/msg/Odometry)", "/tf"):
        assert topic in message


def test_two_scan_topics_none_named(tmp_path):
    write_test_bag(tmp_path / "run", list(synthetic_scans()), scan_topics=("/scan", "/rear"))
    with pytest.raises(SpcoaError, match="/rear, /scan; name one with scan_topic"):
        read_bag(tmp_path / "run")


def test_beam_count_change(tmp_path):
    scans = list(synthetic_scans())
    scans[7] = scans[7][:29]
    write_test_bag(tmp_path / "run", scans)
    with pytest.raises(SpcoaError, match=r"/scan message 7 .*1700000000\.730000 s.* 29 beams"):
        read_bag(tmp_path / "run")


def test_no_tf_chain(tmp_path):
    write_test_bag(tmp_path / "bare", list(synthetic_scans()), tf=False, odom_from=0.2)
    log = read_bag(tmp_path / "bare")
    assert np.isnan(log.pose).all()
    assert "none" in log.notes["reference"] and "/tf" in log.notes["reference"]
    np.testing.assert_array_equal(log.offset, [0.0, 0.0])
    assert "no tf from base_link" in log.notes["offset"]
    # the first two scans (0.03 s, 0.13 s) come before the odometry (from 0.2 s): clamped
    assert log.notes["outside_odometry"] == 2
    np.testing.assert_allclose(log.odometry[0], odom_pose(0.2), atol=1e-6)
    write_test_bag(tmp_path / "tf", list(synthetic_scans()))
    log = read_bag(tmp_path / "tf", map_frame="world")
    assert np.isnan(log.pose).all()
    assert log.notes["reference"].startswith("none: no tf chain from world to base_link")


def test_read_log_dispatches_bags(tmp_path):
    write_test_bag(tmp_path / "run.bag", list(synthetic_scans()), ros=1)
    write_test_bag(tmp_path / "run2", list(synthetic_scans()))
    (storage,) = (tmp_path / "run2").glob("*.db3")
    for path, fmt in ((tmp_path / "run.bag", "ROS 1 bag"), (tmp_path / "run2", "ROS 2 bag"),
                      (storage, "ROS 2 bag")):
        log = read_log(path)
        assert log.notes["format"] == fmt and log.scans == 20 and log.path == str(path)


def test_not_a_bag(tmp_path):
    path = tmp_path / "broken.bag"
    path.write_bytes(b"not a bag at all")
    with pytest.raises(SpcoaError, match="not a readable ROS bag") as err:
        read_log(path)
    assert str(path) in str(err.value)
