"""MCL on a real robot's laser log: the problem of a log on a map, one run's trajectory, and its
metrics against the log's reference poses (tracking from the first pose, or global
localization from particles uniform over the map's free cells)."""

from __future__ import annotations

import json
import time
from functools import partial
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from spcoa_jax.atomic import save_npz_atomic, write_atomic
from spcoa_jax.errors import SpcoaError
from spcoa_jax.localize.mcl import MCLConfig, mcl
from spcoa_jax.localize.presets import LASER_LOG, LogPreset
from spcoa_jax.localize.problem import Problem, field_params
from spcoa_jax.localize.run import test_run_config, test_run_start
from spcoa_jax.logs.laser_log import LaserLog, has_reference, log_sensor, log_stream
from spcoa_jax.metrics import ear, localization_error
from spcoa_jax.robot.grid import OccupancyGrid, distance_field
from spcoa_jax.robot.motion import make_noise
from spcoa_jax.robot.sensor import (
    BeamModel,
    CoarseToFine,
    RangeSensor,
    Tempered,
    beam_params,
    likelihood_field,
    ray_caster,
)
from spcoa_jax.world.stream import Stream

LOG_PARTICLES = 5000  # spcoa localize --log's default M, tracking
LOG_GLOBAL_PARTICLES = 20000  # and with --global: 5,000 found the robot within the first 10 %
# of the scans in 46 of 48 development runs, 20,000 in 48 (docs/log.md)
LOG_LAG = 0  # and no smoother: on the shared logs it made the error worse at every lag tried
# (Intel's odd scans: 0.041 m filtered, 0.061 m smoothed at lag 10, 0.070 m at 30; docs/log.md)
LOG_RUN_JSON, LOG_RUN_NPZ = "log_run.json", "log_run.npz"
CONVERGED_STEPS = 10  # global localization has converged once the error stays < 0.5 m this long
CALIBRATED_FIELD = ("z_hit", "z_rand", "z_max", "sigma_hit")  # what --calibration replaces
SENSORS = ("field", "beam")  # spcoa localize --log --sensor


def calibrated_preset(fitted: dict, preset: LogPreset = LASER_LOG, path=None) -> LogPreset:
    """``preset`` with the likelihood field and the odometry noise α that ``spcoa calibrate
    --log`` printed (``fitted``: its JSON)."""
    keys = (*CALIBRATED_FIELD, "alpha1", "alpha2", "alpha3", "alpha4")
    missing = [k for k in keys if not isinstance(fitted.get(k), (int, float))]
    if missing:
        raise SpcoaError(f"expected the numbers {', '.join(missing)} of 'spcoa calibrate "
                         "--log'", path=path)
    field = preset.likelihood_field._replace(**{k: float(fitted[k]) for k in CALIBRATED_FIELD})
    alpha = tuple(float(fitted[f"alpha{i}"]) for i in range(1, 5))
    return preset._replace(likelihood_field=field, motion=preset.motion._replace(alpha=alpha))


def beam_stride(beams: int, most: int) -> int:
    """The stride that weights at most ``most`` of a scan's ``beams``."""
    return max(1, -(-beams // most))


def scan_model(grid: OccupancyGrid, sensor: RangeSensor, preset: LogPreset, kind: str,
               weight: float):
    """The tempered scan model of ``kind``: the likelihood field (one table lookup a beam) or
    the beam model (a ray cast a beam; max-range and short readings in its mixture)."""
    if kind not in SENSORS:
        raise SpcoaError(f"unknown sensor model {kind!r}, expected one of {', '.join(SENSORS)}",
                         key="sensor")
    if kind == "beam":
        # uncapped distances: a ray through open space jumps to the nearest wall at once,
        # where the field's 2 m cap would step a no-return beam 40 times to 80 m
        caster = ray_caster(grid, distance_field(grid, max_dist=None))
        model = BeamModel(caster, sensor, beam_params(*preset.beam))
    else:
        model = likelihood_field(grid, sensor, field_params(preset.likelihood_field))
    return Tempered(model, jnp.float32(weight))


def log_geometry(log: LaserLog, preset: LogPreset = LASER_LOG) -> tuple[RangeSensor, Stream]:
    """The beams MCL weights (at most the preset's count, evenly strided) and the log's stream
    over them."""
    stride = beam_stride(log.ranges.shape[1], preset.scan.beams)
    return log_sensor(log, stride), log_stream(log, stride)


def log_problem(log: LaserLog, grid: OccupancyGrid, preset: LogPreset = LASER_LOG,
                tracking: bool = True, sensor_model: str = "field") -> Problem:
    """The localization problem of ``log`` on ``grid``: the likelihood field of the preset over
    every stride-th beam, tempered, and its odometry noise, as the preset says for tracking or
    for global localization (which starts with the coarse field: :class:`CoarseToFine`);
    ``sensor_model`` "beam" scores by the ray-cast beam model instead of the field."""
    if not has_reference(log):
        raise SpcoaError("the log has scans without a reference pose to measure errors against",
                         path=log.path)
    sensor, stream = log_geometry(log, preset)
    run = preset.tracking if tracking else preset.global_localization
    fine = scan_model(grid, sensor, preset, sensor_model, run.scan_weight)
    model = fine
    if not tracking:
        coarse = preset.coarse
        wide = preset.likelihood_field._replace(sigma_hit=coarse.sigma_hit)
        model = CoarseToFine(Tempered(likelihood_field(grid, sensor, field_params(wide)),
                                      jnp.float32(coarse.scan_weight)), fine,
                             jnp.float32(coarse.radius))
    return Problem(grid, sensor, model,
                   make_noise(*(run.noise_scale * a for a in preset.motion.alpha)), stream,
                   np.zeros(0, int), np.ones(log.scans, bool), ())


@partial(jax.jit, static_argnames=("num_particles", "config", "global_start"))
def track(key, problem: Problem, *, num_particles: int, config: MCLConfig, global_start: bool):
    """One MCL run over the log → the filtered mean poses [T, 3] and the smoothed ones."""
    k_run, start = test_run_start(key, problem, num_particles, global_start)
    _, trace = mcl(k_run, start, problem.stream.u, problem.stream.z, problem.model,
                   problem.noise, test_run_config(config, global_start), grid=problem.grid)
    return trace.mean, trace.smoothed


class LogRun(NamedTuple):
    """One run: estimates [T, 3] (filtered), smoothed [T, 3], errors [T] (filtered), seconds of
    the compiled run, compile_seconds of its first call."""

    estimates: np.ndarray
    smoothed: np.ndarray
    errors: np.ndarray
    seconds: float
    compile_seconds: float


def run_log(keys, problem: Problem, *, num_particles: int, config: MCLConfig,
            global_start: bool) -> list[LogRun]:
    """:func:`track` with each of ``keys`` (one run a seed, one after another, so a seed's
    numbers do not depend on the others), compiled once first, so ``seconds`` is the filter's
    time alone."""
    static = dict(num_particles=num_particles, config=config, global_start=global_start)
    t0 = time.perf_counter()
    compiled = track.lower(keys[0], problem, **static).compile()
    compile_seconds = time.perf_counter() - t0
    runs = []
    for key in keys:  # seeds, not particles: each run is one compiled scan
        t1 = time.perf_counter()
        mean, smoothed = jax.block_until_ready(compiled(key, problem))
        seconds = time.perf_counter() - t1
        errors = np.asarray(localization_error(mean, problem.stream.x_true))
        runs.append(LogRun(np.asarray(mean), np.asarray(smoothed), errors, seconds,
                           compile_seconds))
    return runs


def converged_step(errors: np.ndarray, threshold: float = 0.5,
                   steps: int = CONVERGED_STEPS) -> int | None:
    """The first step from which the error stays under ``threshold`` for ``steps`` steps (or to
    the end); None if it never does."""
    below = np.asarray(errors) < threshold
    for t in np.flatnonzero(below):  # host code, once a run
        if below[t:t + steps].all():
            return int(t)
    return None


def run_summary(log: LaserLog, run: LogRun, global_start: bool) -> dict:
    """One run's metrics: errors and EAR (filtered and smoothed), time and real-time factor,
    and for global localization the step it converged at and the error and EAR after."""
    err = run.errors
    smoothed = np.asarray(localization_error(run.smoothed, log.pose))
    out = {"mean_error_m": float(err.mean()), "EAR": float(ear(err)),
           "median_error_m": float(np.median(err)),
           "smoothed_mean_error_m": float(smoothed.mean()), "smoothed_EAR": float(ear(smoothed)),
           "seconds": run.seconds,
           "real_time_factor": (log.duration_s / run.seconds if log.duration_s else None)}
    if global_start:
        step = converged_step(err)
        after = err[step:] if step is not None else None
        out["converged_step"] = step
        out["converged_fraction"] = None if step is None else step / err.size
        out["EAR_after_convergence"] = None if step is None else float(ear(after))
        out["mean_error_after_convergence_m"] = None if step is None else float(after.mean())
    return out


def log_summary(log: LaserLog, runs: list[LogRun], seeds, global_start: bool) -> dict:
    """The JSON of a log's runs: each metric's mean over the seeds (a single seed's own value;
    None if a run has none: a global run that never converged), the seeds' own values under
    ``per_seed``, and the log's steps, duration and compile time."""
    rows = [run_summary(log, run, global_start) for run in runs]
    per_seed = {k: [row[k] for row in rows] for k in rows[0]}
    mean = rows[0] if len(rows) == 1 else {
        k: (None if any(v is None for v in vs) else float(np.mean(vs)))
        for k, vs in per_seed.items()}
    if global_start:
        mean["converged_runs"] = sum(v is not None for v in per_seed["converged_step"])
    return {**mean, "steps": log.scans, "seeds": list(seeds), "log_seconds": log.duration_s,
            "compile_seconds": runs[0].compile_seconds, "per_seed": per_seed}


def save_log_run(folder, grid: OccupancyGrid, log: LaserLog, run: LogRun, result: dict) -> None:
    """Write a run for ``spcoa plot``: ``log_run.npz`` (the map, the reference, filtered and
    smoothed trajectories, the errors) and ``log_run.json`` (the command's JSON)."""
    folder = Path(folder)
    save_npz_atomic(folder / LOG_RUN_NPZ, occupancy=np.asarray(grid.occupancy, np.float32),
                    unknown=np.asarray(grid.unknown), resolution=np.float32(grid.resolution),
                    origin=np.asarray(grid.origin, np.float32),
                    reference=np.asarray(log.pose, np.float32),
                    estimates=run.estimates.astype(np.float32),
                    smoothed=run.smoothed.astype(np.float32), errors=run.errors.astype(np.float32))
    write_atomic(folder / LOG_RUN_JSON, json.dumps(result).encode())
