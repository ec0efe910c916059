"""CARMEN logs: what the reader returns for a log whose contents are known, and the clear error
of each way a log goes wrong (naming the file and line), on synthetic logs and the shared ones."""

import math

import numpy as np
import pytest
from laser_logs import BEAMS, MAX_RANGE, carmen_lines, known_run, write_carmen

from spcoa_jax.errors import SpcoaError
from spcoa_jax.logs import read_log
from spcoa_jax.logs.carmen import read_carmen


@pytest.fixture(scope="module")
def run():
    return known_run(steps=12)


@pytest.mark.parametrize("compress", [False, True])
def test_reads_back_what_was_written(tmp_path, run, compress):
    path = write_carmen(tmp_path / "run.log", carmen_lines(run), compress)
    log = read_log(path)
    assert log.scans == 12 and log.ranges.shape == (12, BEAMS)
    np.testing.assert_allclose(log.ranges, run.ranges, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(log.pose, run.poses, atol=1e-5)
    # the corrected-log style: the scans' odometry fields equal their poses, so ODOM is used
    np.testing.assert_allclose(log.odometry, run.odometry, atol=1e-5)
    assert "ODOM" in log.notes["odometry"]
    # 181 beams over 180°: 1° apart from -90° to +90°
    np.testing.assert_allclose(log.angles, np.deg2rad(np.arange(-90, 91)), atol=1e-6)
    assert log.max_range == MAX_RANGE and log.notes["max_range"].startswith("PARAM")
    assert log.notes["ignored"] == {"NEFF": 12}
    assert log.duration_s == pytest.approx(run.times[-1] - run.times[0], abs=1e-3)


def test_a_raw_log_uses_its_scans_odometry_fields(tmp_path, run):
    lines = [line for line in carmen_lines(run, own_odometry=True) if not line.startswith("ODOM")]
    log = read_carmen(write_carmen(tmp_path / "raw.log", lines))
    np.testing.assert_allclose(log.odometry, run.odometry, atol=1e-5)
    assert log.notes["odometry"] == "the scans' own odometry fields"


def test_odometry_is_the_last_odom_before_each_scan(tmp_path, run):
    lines = carmen_lines(run)
    scan = next(i for i, line in enumerate(lines) if line.startswith("FLASER"))
    # a later ODOM after the first scan, stamped earlier (loggers' jitter): file order counts
    lines.insert(scan + 1, "ODOM 5 5 0 0 0 0 0.001 host 0.001")
    log = read_carmen(write_carmen(tmp_path / "jitter.log", lines))
    np.testing.assert_allclose(log.odometry[1], run.odometry[1], atol=1e-5)
    np.testing.assert_allclose(log.odometry[0], run.odometry[0], atol=1e-5)


def test_geometry_from_params_and_the_even_beam_count(tmp_path, run):
    """180 beams (a FLASER without its 181st): 1° apart from -90°; PARAM offset and fov read."""
    lines = [line for line in carmen_lines(run, params={"robot_frontlaser_offset": 0.2})]
    lines = [_drop_last_beam(line) if line.startswith("FLASER") else line for line in lines]
    log = read_carmen(write_carmen(tmp_path / "even.log", lines))
    np.testing.assert_allclose(log.angles, np.deg2rad(np.arange(-90, 90)), atol=1e-6)
    np.testing.assert_allclose(log.offset, [0.2, 0.0])
    # no PARAM max range: the log's largest reading is the no-return value
    assert log.max_range == pytest.approx(float(run.ranges[:, :-1].max()), rel=1e-5)


def _drop_last_beam(line: str) -> str:
    fields = line.split()
    n = int(fields[1])
    return " ".join(["FLASER", str(n - 1), *fields[2:1 + n], *fields[2 + n:]])


def test_robotlaser_carries_its_own_geometry(tmp_path):
    ranges = [1.0, 2.0, 3.0, 50.0]
    line = ("ROBOTLASER1 0 -0.5 1.5 0.5 30 0.01 0 4 " + " ".join(map(str, ranges)) +
            " 0 0.1 0.2 0.3 1 2 0.3 0 0 0 0 0 12.5 host 12.5")
    lines = ["ODOM 0 0 0 0 0 0 12.0 host 12.0", line, line.replace("12.5", "13.5"),
             "ODOM 1 0 0 0 0 0 14.0 host 14.0"]
    log = read_carmen(write_carmen(tmp_path / "robot.log", lines))
    np.testing.assert_allclose(log.angles, [-0.5, 0.0, 0.5, 1.0])
    assert log.max_range == 30.0
    np.testing.assert_allclose(log.pose[0], [1, 2, 0.3])


def _cut(line: str) -> str:
    return line[:len(line) // 2]


def _not_a_number(line: str) -> str:
    fields = line.split()
    fields[3] = "oops"  # the second range
    return " ".join(fields)


@pytest.mark.parametrize("mangle, expected", [(_cut, "truncated"),
                                              (_not_a_number, "field 3 is 'oops'")])
def test_a_malformed_scan_line_names_its_line(tmp_path, run, mangle, expected):
    lines = carmen_lines(run)
    k = [i for i, line in enumerate(lines) if line.startswith("FLASER")][3]
    lines[k] = mangle(lines[k])
    path = write_carmen(tmp_path / "bad.log", lines)
    with pytest.raises(SpcoaError, match=expected) as err:
        read_carmen(path)
    assert err.value.line == k + 1 and str(path) in str(err.value)


def test_a_beam_count_that_disagrees_with_param_is_an_error(tmp_path, run):
    params = {"laser_front_laser_fov": math.pi, "laser_front_laser_resolution": 0.5}
    path = write_carmen(tmp_path / "param.log", carmen_lines(run, params=params))
    with pytest.raises(SpcoaError, match="181 beams a scan.*give 361") as err:
        read_carmen(path)
    assert err.value.line is not None


def test_a_scan_with_another_beam_count_is_an_error(tmp_path, run):
    lines = carmen_lines(run)
    k = [i for i, line in enumerate(lines) if line.startswith("FLASER")][5]
    lines[k] = _drop_last_beam(lines[k])
    with pytest.raises(SpcoaError, match="has 180 beams") as err:
        read_carmen(write_carmen(tmp_path / "count.log", lines))
    assert err.value.line == k + 1


def test_logs_without_scans_or_odometry_or_text_are_errors(tmp_path, run):
    with pytest.raises(SpcoaError, match="no front laser scans"):
        read_carmen(write_carmen(tmp_path / "empty.log", ["ODOM 0 0 0 0 0 0 1 h 1"]))
    no_odom = [line for line in carmen_lines(run) if not line.startswith("ODOM")]
    with pytest.raises(SpcoaError, match="no ODOM messages"):
        read_carmen(write_carmen(tmp_path / "no_odom.log", no_odom))
    binary = tmp_path / "binary.log"
    binary.write_bytes(b"FLASER 1 \xff\xfe\n")
    with pytest.raises(SpcoaError, match="not ASCII") as err:
        read_carmen(binary)
    assert err.value.line == 1


SHARED = {"intel": (910, 180, 81.83), "aces": (440, 180, 50.0), "csail": (406, 361, 50.0)}


@pytest.mark.parametrize("name", SHARED)
def test_the_shared_logs(datasets, name):
    scans, beams, max_range = SHARED[name]
    log = read_log(datasets / "carmen" / f"{name}-corrected.log.gz")
    assert log.ranges.shape == (scans, beams)
    assert log.max_range == pytest.approx(max_range, rel=1e-5)
    assert log.notes["ignored"] == {"NEFF": scans}
    assert np.isfinite(log.pose).all() and np.isfinite(log.odometry).all()
    step = np.diff(log.angles)
    np.testing.assert_allclose(step, np.deg2rad(0.5 if beams == 361 else 1.0), rtol=1e-4)
    # CSAIL's stamps are printed with 6 digits: they cannot time the log
    assert (log.duration_s is None) == (name == "csail")
