"""MCL on laser logs: a simulated log whose poses are known is tracked and found globally;
``spcoa map`` → ``spcoa localize --log --out`` → ``spcoa plot`` end to end; the pieces
(convergence step, coarse-to-fine field, scan ranges, calibration file) against oracles."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from laser_logs import carmen_lines, known_run, write_carmen, write_known_bag

from spcoa_jax.cli import main as spcoa
from spcoa_jax.cli.log_args import parse_slice
from spcoa_jax.errors import SpcoaError
from spcoa_jax.localize.log_run import (
    calibrated_preset,
    converged_step,
    log_problem,
    log_summary,
    run_log,
)
from spcoa_jax.localize.mcl import MCLConfig
from spcoa_jax.logs.laser_log import LaserLog, log_sensor, split_log
from spcoa_jax.robot.mapping import build_map
from spcoa_jax.robot.sensor import CoarseToFine, Tempered, likelihood_field, make_sensor

PARTICLES = 1000


@pytest.fixture(scope="module")
def log():
    run = known_run()
    return LaserLog("room", run.times, run.ranges, run.odometry, run.poses,
                    np.asarray(make_sensor(run.ranges.shape[1], np.pi, 8.0).angles), 8.0,
                    np.zeros(2), float(run.times[-1] - run.times[0]), {})


@pytest.fixture(scope="module")
def grid(log):
    # the even scans map the room; the odd ones are localized on it
    even = split_log(log, 0, None, 2)
    return build_map(even.pose, even.ranges, log_sensor(even))


@pytest.mark.parametrize("global_start", [False, True])
def test_a_known_run_is_tracked_and_found(log, grid, global_start):
    odd = split_log(log, 1, None, 2)
    problem = log_problem(odd, grid, tracking=not global_start)
    keys = [jax.random.key(s) for s in range(2)]
    runs = run_log(keys, problem, num_particles=PARTICLES, config=MCLConfig(),
                   global_start=global_start)
    summary = log_summary(odd, runs, range(2), global_start)
    if global_start:
        # converged within the first 10 % of the scans, and stays found
        assert summary["converged_runs"] == 2
        assert max(summary["per_seed"]["converged_step"]) <= 0.1 * odd.scans
        assert min(summary["per_seed"]["EAR_after_convergence"]) >= 0.95
    else:
        assert summary["EAR"] == 1.0 and summary["mean_error_m"] < 0.06
    assert summary["steps"] == odd.scans and summary["real_time_factor"] > 1


def test_map_localize_and_plot_end_to_end(tmp_path, capsys):
    run = known_run(steps=60)
    path = write_carmen(tmp_path / "room.log", carmen_lines(run))
    assert spcoa(["map", "--log", str(path), "--out", str(tmp_path / "map"),
                  "--scan-range", "::2"]) == 0
    capsys.readouterr()
    assert spcoa(["localize", "--log", str(path), "--map", str(tmp_path / "map" / "map.yaml"),
                  "--scan-range", "1::2", "--particles", str(PARTICLES),
                  "--out", str(tmp_path / "run")]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in ("mean_error_m", "EAR", "steps", "seconds", "real_time_factor", "units",
                "extent_m"):
        assert key in result
    assert result["steps"] == 30 and result["units"] == "m" and result["EAR"] == 1.0
    assert json.loads((tmp_path / "run" / "log_run.json").read_text()) == result
    assert spcoa(["plot", str(tmp_path / "run"), "--dpi", "40"]) == 0
    assert (tmp_path / "run" / "figures" / "log_run.png").stat().st_size > 1000


def test_a_bag_maps_and_localizes_as_its_carmen_log(tmp_path, capsys):
    """The same run as a ROS 2 bag and as a CARMEN log: the same LaserLog, and the bag goes
    through spcoa map and spcoa localize --log."""
    from spcoa_jax.logs import read_log

    run = known_run(steps=40)
    bag = write_known_bag(tmp_path / "room_bag", run)
    from_bag = read_log(bag)
    from_carmen = read_log(write_carmen(tmp_path / "room.log", carmen_lines(run)))
    for name in ("ranges", "pose", "odometry", "angles"):
        np.testing.assert_allclose(getattr(from_bag, name), getattr(from_carmen, name), atol=1e-4)
    assert spcoa(["map", "--bag", str(bag), "--out", str(tmp_path / "map"),
                  "--scan-range", "::2"]) == 0
    capsys.readouterr()
    assert spcoa(["localize", "--bag", str(bag), "--map", str(tmp_path / "map" / "map.yaml"),
                  "--scan-range", "1::2", "--particles", str(PARTICLES)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["log_notes"]["format"] == "ROS 2 bag" and result["EAR"] == 1.0


def test_localize_log_needs_a_map(tmp_path, capsys):
    path = write_carmen(tmp_path / "room.log", carmen_lines(known_run(steps=4)))
    assert spcoa(["localize", "--log", str(path), "--out", str(tmp_path / "run")]) == 2
    assert "--log and --bag need --map" in capsys.readouterr().err
    # --bag refuses what is not a bag, writing nothing
    assert spcoa(["map", "--bag", str(path), "--out", str(tmp_path / "map")]) == 2
    assert "not a ROS bag" in capsys.readouterr().err and not (tmp_path / "map").exists()
    assert not (tmp_path / "run").exists()


def test_converged_step():
    e = np.array([3.0, 0.1, 2.0, 0.2, 0.1, 0.3, 0.2])
    assert converged_step(e, 0.5, steps=3) == 3
    assert converged_step(e, 0.5, steps=10) == 3  # to the end counts
    assert converged_step(np.full(5, 1.0), 0.5) is None


def test_coarse_to_fine_picks_by_the_beliefs_spread():
    from spcoa_jax.robot.grid import make_grid

    occ = np.zeros((40, 40), np.float32)
    occ[0] = occ[-1] = occ[:, 0] = occ[:, -1] = 1
    grid, sensor = make_grid(occ, 0.05), make_sensor(8, np.pi, 3.0)
    fine = Tempered(likelihood_field(grid, sensor), jnp.float32(1.0))
    coarse = Tempered(likelihood_field(grid, sensor), jnp.float32(0.1))
    model = CoarseToFine(coarse, fine, jnp.float32(0.3))
    z = jnp.full(8, 0.5)
    gathered = jnp.tile(jnp.array([[1.0, 1.0, 0.0]]), (4, 1))
    spread = gathered.at[:, 0].add(jnp.array([-0.5, 0.5, -0.5, 0.5]))
    w = jnp.full(4, -jnp.log(4.0))
    np.testing.assert_allclose(model.belief_log_likelihood(z, gathered, w),
                               fine.log_likelihood(z, gathered), rtol=1e-6)
    np.testing.assert_allclose(model.belief_log_likelihood(z, spread, w),
                               coarse.log_likelihood(z, spread), rtol=1e-6)


def test_scan_ranges():
    assert parse_slice(":5", 10) == (0, 5, 1)
    assert parse_slice("1::2", 10) == (1, 10, 2)
    assert parse_slice("-4:", 10) == (6, 10, 1)
    for bad in ("5", "a:b", "::0", "9:"):
        with pytest.raises(SpcoaError, match="scan-range"):
            parse_slice(bad, 10)


def test_a_calibration_file_must_hold_the_fit():
    fitted = {"z_hit": 0.9, "z_rand": 0.05, "z_max": 0.05, "sigma_hit": 0.04,
              **{f"alpha{i}": 0.01 * i for i in range(1, 5)}}
    preset = calibrated_preset(fitted)
    assert preset.likelihood_field.sigma_hit == 0.04 and preset.motion.alpha[3] == 0.04
    with pytest.raises(SpcoaError, match="alpha2"):
        calibrated_preset({k: v for k, v in fitted.items() if k != "alpha2"})
