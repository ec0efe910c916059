"""Occupancy mapping from known poses: the map of a simulated run recovers the world's walls and
free space, a no-return beam clears without marking, and ``spcoa map`` writes a map_server map
that reads back as the same classes (and nothing when the log cannot be mapped)."""

import json

import jax.numpy as jnp
import numpy as np
import pytest
from laser_logs import carmen_lines, known_run, write_carmen

from kernels.distance import edt
from spcoa_jax.cli import main as spcoa
from spcoa_jax.robot.grid import free_mask, make_grid, occupied_mask, world_to_cell
from spcoa_jax.robot.mapping import MapSettings, build_map
from spcoa_jax.robot.sensor import make_sensor
from spcoa_jax.world.ros_map import read_ros_map

SETTINGS = MapSettings()


@pytest.fixture(scope="module")
def run():
    return known_run(clean=True)


@pytest.fixture(scope="module")
def room_map(run):
    sensor = make_sensor(run.ranges.shape[1], np.pi, 8.0)
    return build_map(run.poses, run.ranges, sensor, SETTINGS)


def _truth_at(grid, true_grid, mask):
    """The true grid's cells under the centres of ``grid``'s cells in ``mask``."""
    rows, cols = np.nonzero(np.asarray(mask))
    xy = np.asarray(grid.origin[:2]) + (np.stack([cols, rows], 1) + 0.5) * float(grid.resolution)
    rc = np.asarray(world_to_cell(true_grid, jnp.asarray(xy)))
    h, w = true_grid.shape
    inside = (rc[:, 0] >= 0) & (rc[:, 0] < h) & (rc[:, 1] >= 0) & (rc[:, 1] < w)
    return rc[inside], inside


def test_the_map_recovers_the_walls_and_the_free_space(run, room_map):
    true = run.grid
    wall = np.asarray(occupied_mask(true))
    # metres from each true cell to the nearest true wall cell
    near_wall = np.asarray(edt(jnp.asarray(wall))) * float(true.resolution)
    occ = occupied_mask(room_map, SETTINGS.occupied_thresh)
    rc, _ = _truth_at(room_map, true, occ)
    # mapped walls lie on true walls: within one cell plus the 3 cm scan noise
    assert np.mean(near_wall[rc[:, 0], rc[:, 1]] <= 0.08) > 0.95
    free = free_mask(room_map, SETTINGS.free_thresh)
    rc, inside = _truth_at(room_map, true, free)
    assert inside.all()  # no free cell outside the world (the room is closed)
    assert np.mean(~wall[rc[:, 0], rc[:, 1]]) > 0.995
    # and most of the world's open floor is mapped free
    true_free = np.asarray(free_mask(true)).sum() * float(true.resolution) ** 2
    mapped_free = float(np.sum(free)) * SETTINGS.resolution ** 2
    assert 0.8 * true_free < mapped_free < 1.05 * true_free


def test_a_no_return_beam_clears_without_marking():
    sensor = make_sensor(5, np.pi / 2, 4.0)
    poses = np.zeros((1, 3), np.float32)
    grid = build_map(poses, np.full((1, 5), 4.0, np.float32), sensor, SETTINGS)
    assert not np.asarray(occupied_mask(grid, SETTINGS.occupied_thresh)).any()
    # every beam cleared its 4 m: about 4 / 0.05 cells each, seen once, p 0.4
    cleared = ~np.asarray(grid.unknown) & (np.asarray(grid.occupancy) < 0.5)
    assert cleared.sum() > 5 * 3.5 / 0.05
    hit = build_map(poses, np.full((1, 5), 2.0, np.float32), sensor, SETTINGS)
    assert np.asarray(occupied_mask(hit, SETTINGS.occupied_thresh)).sum() == 5


def test_spcoa_map_writes_a_map_that_reads_back(tmp_path, run, room_map, capsys):
    log = write_carmen(tmp_path / "room.log.gz", carmen_lines(run), compress=True)
    assert spcoa(["map", "--log", str(log), "--out", str(tmp_path / "map")]) == 0
    result = json.loads(capsys.readouterr().out)
    back = read_ros_map(tmp_path / "map" / "map.yaml")
    assert back.shape == room_map.shape and result["cells"] == list(room_map.shape)
    # the same classes (the log prints 6 digits, so a cell on a class boundary may flip)
    for back_mask, mask in [(free_mask(back), free_mask(room_map, SETTINGS.free_thresh)),
                            (occupied_mask(back),
                             occupied_mask(room_map, SETTINGS.occupied_thresh))]:
        assert np.mean(np.asarray(back_mask) != np.asarray(mask)) < 1e-3
    assert json.loads((tmp_path / "map" / "map.json").read_text())["scans"] == run.poses.shape[0]


def test_a_log_that_cannot_be_mapped_writes_nothing(tmp_path, run, capsys):
    lines = carmen_lines(run)
    k = [i for i, line in enumerate(lines) if line.startswith("FLASER")][2]
    lines[k] = lines[k][:40]
    log = write_carmen(tmp_path / "bad.log", lines)
    assert spcoa(["map", "--log", str(log), "--out", str(tmp_path / "map")]) == 2
    assert f"line {k + 1}" in capsys.readouterr().err
    assert not (tmp_path / "map").exists()


def test_the_grid_is_on_the_resolution_lattice():
    grid = build_map(np.array([[0.013, 0.021, 0.0]], np.float32),
                     np.full((1, 3), 1.0, np.float32), make_sensor(3, 1.0, 4.0), SETTINGS)
    origin = np.asarray(grid.origin[:2]) / SETTINGS.resolution
    np.testing.assert_allclose(origin, np.round(origin), atol=1e-4)
    assert isinstance(grid, type(make_grid(np.zeros((1, 1)), 0.05)))
