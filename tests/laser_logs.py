"""Synthetic logs for the tests, from a built-in world's simulated run whose poses and odometry
are known: CARMEN logs written line by line as the CARMEN logger writes them, and ROS bags
written with the rosbags library itself."""

from __future__ import annotations

import gzip
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from spcoa_jax.robot.motion import compose
from spcoa_jax.robot.sensor import beam_params, make_sensor
from spcoa_jax.world.scenario import make_trial

BEAMS, MAX_RANGE, EVERY = 181, 8.0, 5


class KnownRun(NamedTuple):
    """Keyframes of a simulated run: poses [T, 3], odometry poses [T, 3], ranges [T, B],
    times [T], and the world's true grid."""

    poses: np.ndarray
    odometry: np.ndarray
    ranges: np.ndarray
    times: np.ndarray
    grid: object


def known_run(seed: int = 0, every: int = EVERY, steps: int | None = None,
              clean: bool = False) -> KnownRun:
    """Every ``every``-th step of the room's teaching run ``seed`` (181 beams, 1° apart, 8 m):
    the odometry poses integrate the run's noisy increments from the true start. The scans
    have the built-in worlds' noise (short, random and dropped readings), or with ``clean``
    only 2 cm Gaussian noise on each true range."""
    noise = beam_params(1.0, 0.0, 0.0, 0.0, 0.02) if clean else None
    trial = make_trial("room", seed, sensor=make_sensor(BEAMS, np.pi, MAX_RANGE),
                       scan_noise=noise)
    u = np.asarray(trial.stream.u)

    def step(x, u_t):
        x = compose(x, u_t)
        return x, x

    _, odometry = jax.lax.scan(step, trial.stream.x0, u)
    keep = np.arange(0, u.shape[0], every)[:steps]
    return KnownRun(np.asarray(trial.stream.x_true)[keep], np.asarray(odometry)[keep],
                    np.asarray(trial.stream.z)[keep], 0.2 * (keep + 1.0), trial.grid)


TF_TYPES = {"tf/msg/tfMessage": "geometry_msgs/TransformStamped[] transforms",
            "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms"}


class BagMessages:
    """ROS message builders for one typestore, for the bags the tests write with the rosbags
    library itself (ROS 1's headers carry a seq, ROS 2's do not)."""

    def __init__(self, ros: int, tf_type: str):
        self.ts = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
        if tf_type not in self.ts.types:  # Noetic's store has no tf types
            self.ts.register(get_types_from_msg(TF_TYPES[tf_type], tf_type))
        self.ros, self.types = ros, self.ts.types

    def serialize(self, msg, msgtype):
        if self.ros == 1:
            return self.ts.serialize_ros1(msg, msgtype)
        return self.ts.serialize_cdr(msg, msgtype)

    def header(self, ns, frame):
        t = self.types
        stamp = t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        seq = {"seq": 0} if self.ros == 1 else {}
        return t["std_msgs/msg/Header"](**seq, stamp=stamp, frame_id=frame)

    def quaternion(self, yaw):
        return self.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=np.sin(yaw / 2),
                                                          w=np.cos(yaw / 2))

    def odometry(self, ns, pose):
        t = self.types
        point = t["geometry_msgs/msg/Point"](x=pose[0], y=pose[1], z=0.0)
        inner = t["geometry_msgs/msg/Pose"](position=point, orientation=self.quaternion(pose[2]))
        still = t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        twist = t["geometry_msgs/msg/Twist"](linear=still, angular=still)
        return t["nav_msgs/msg/Odometry"](
            header=self.header(ns, "odom"), child_frame_id="base_link",
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=inner, covariance=np.zeros(36)),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist,
                                                             covariance=np.zeros(36)))

    def transform(self, ns, parent, child, pose):
        t = self.types
        move = t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](x=pose[0], y=pose[1], z=0.0),
            rotation=self.quaternion(pose[2]))
        return t["geometry_msgs/msg/TransformStamped"](header=self.header(ns, parent),
                                                       child_frame_id=child, transform=move)


def write_known_bag(path: Path, run: KnownRun) -> Path:
    """The run as a ROS 2 bag: /scan (181 beams, 1° apart from −90°, 8 m), /odom (its odometry
    poses) and /tf map→base_link (its poses), stamped at its times."""
    m = BagMessages(2, "tf2_msgs/msg/TFMessage")
    t = m.types
    kinds = {"/scan": "sensor_msgs/msg/LaserScan", "/odom": "nav_msgs/msg/Odometry",
             "/tf": "tf2_msgs/msg/TFMessage"}
    with Writer2(path, version=9) as writer:
        conns = {topic: writer.add_connection(topic, kind, typestore=m.ts)
                 for topic, kind in kinds.items()}
        for x, o, z, s in zip(run.poses, run.odometry, run.ranges, run.times):
            ns = int(round(s * 1e9))
            scan = t["sensor_msgs/msg/LaserScan"](
                header=m.header(ns, "base_link"), angle_min=-np.pi / 2,
                angle_max=np.pi / 2, angle_increment=np.pi / 180, time_increment=0.0,
                scan_time=0.1, range_min=0.0, range_max=MAX_RANGE,
                ranges=np.asarray(z, np.float32), intensities=np.zeros(0, np.float32))
            tf = t["tf2_msgs/msg/TFMessage"](transforms=[m.transform(ns, "map", "base_link", x)])
            for topic, msg in (("/scan", scan), ("/odom", m.odometry(ns, o)), ("/tf", tf)):
                writer.write(conns[topic], ns, m.serialize(msg, kinds[topic]))
    return path


def _numbers(values) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def carmen_lines(run: KnownRun, own_odometry: bool = False, params=None) -> list[str]:
    """The log's lines: PARAMs, then per keyframe an ODOM (its odometry pose) and a FLASER
    whose two poses are the corrected pose (``own_odometry``: the odometry pose second, as a
    raw log), and a NEFF line the readers do not need."""
    params = {"robot_front_laser_max": MAX_RANGE} if params is None else params
    lines = ["# CARMEN Logfile", *(f"PARAM {k} {v} nohost 0" for k, v in params.items())]
    for x, o, z, t in zip(run.poses, run.odometry, run.ranges, run.times):
        lines.append(f"ODOM {_numbers(o)} 0 0 0 {t - 0.05:.3f} host {t - 0.05:.3f}")
        second = o if own_odometry else x
        lines.append(f"FLASER {len(z)} {_numbers(z)} {_numbers(x)} {_numbers(second)} "
                     f"{t:.3f} host {t:.3f}")
        lines.append(f"NEFF 100 {t:.3f} host {t:.3f}")
    return lines


def write_carmen(path: Path, lines: list[str], compress: bool = False) -> Path:
    data = ("\n".join(lines) + "\n").encode("ascii")
    if compress:
        data = gzip.compress(data)
    path.write_bytes(data)
    return path
