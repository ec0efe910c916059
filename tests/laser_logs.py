"""Synthetic CARMEN logs for the tests: written line by line as the CARMEN logger writes them,
from a built-in world's simulated run whose poses and odometry are known."""

from __future__ import annotations

import gzip
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np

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
