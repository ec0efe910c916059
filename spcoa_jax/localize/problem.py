"""A localization problem: everything one MCL run needs, from a generated trial or a dataset.

A problem holds its sensor model composed once (:class:`~spcoa_jax.robot.sensor.SensorModel`,
e.g. ``Tempered(BeamSkip(LikelihoodField(...)))``), built by :func:`trial_problem` and
:func:`data_problem` from the presets (:mod:`spcoa_jax.localize.presets`), so a run never
decides at run time which parts apply. Problems of one source share shapes once
:func:`length_groups` has padded each stream to :func:`padded_steps` of its own length, so the
trials of a group run as one program (:func:`~spcoa_jax.rows.run_rows`).
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.localize.presets import BUILTIN, SIGVERSE_V2, FieldSetting
from spcoa_jax.robot.grid import OccupancyGrid
from spcoa_jax.robot.motion import OdometryNoise, make_noise
from spcoa_jax.robot.sensor import (
    BeamSkip,
    DistanceFilter,
    LikelihoodFieldParams,
    RangeSensor,
    SensorModel,
    ShortReadings,
    Tempered,
    beam_skip,
    likelihood_field,
    likelihood_field_params,
    range_lookup,
    short_params,
)
from spcoa_jax.speech.syllables import romaji_to_syllables, syllables_to_kana
from spcoa_jax.world.layouts import held_out_sentence
from spcoa_jax.world.scenario import Trial, make_test_trial, make_trial
from spcoa_jax.world.spcodataset import SpCoData, load_spcodataset
from spcoa_jax.world.stream import Stream


class Problem(NamedTuple):
    """grid: the map; sensor: the beam geometry of the stream's scans; model: the sensor model
    p(z_t | x_t) MCL weights particles with; noise: odometry noise α; stream: the run;
    teach_steps [N]: stream steps of the teaching utterances; valid [T]: steps that are real
    (False on padding added by :func:`stack`); test_sentences: the held-out utterance
    (hiragana) spoken at each teaching step when localizing with learned concepts
    ("ここ わ ** だ よ", never used in learning)."""

    grid: OccupancyGrid
    sensor: RangeSensor
    model: SensorModel
    noise: OdometryNoise
    stream: Stream
    teach_steps: np.ndarray
    valid: np.ndarray
    test_sentences: tuple[str, ...]


def field_params(setting: FieldSetting) -> LikelihoodFieldParams:
    """A preset's likelihood-field weights as the model's parameters."""
    return likelihood_field_params(**setting._asdict())


def trial_problem(trial: Trial, beam_stride: int = BUILTIN.scan.beam_stride) -> Problem:
    """The problem of a generated trial (a teaching run or a test run of a built-in world; its
    true poses are exact), weighting every ``beam_stride``-th beam by the likelihood field, the
    held-out phrase of each taught name as its test utterances."""
    sensor = trial.sensor._replace(angles=trial.sensor.angles[::beam_stride])
    stream = trial.stream._replace(z=trial.stream.z[:, ::beam_stride])
    spoken = tuple(held_out_sentence(trial.world.names_kana[n]) for n in trial.teach_name)
    model = likelihood_field(trial.grid, sensor, field_params(BUILTIN.likelihood_field))
    return Problem(trial.grid, sensor, model, trial.odometry_noise, stream, trial.teach_steps,
                   np.ones(trial.stream.u.shape[0], bool), spoken)


def world_problem(world: str, seed: int, beam_stride: int = BUILTIN.scan.beam_stride) -> Problem:
    """Teaching run ``seed`` of a built-in world (:func:`~spcoa_jax.world.scenario.make_trial`)."""
    return trial_problem(make_trial(world, seed), beam_stride)


def world_test_problem(world: str, seed: int, trial: int,
                       beam_stride: int = BUILTIN.scan.beam_stride) -> Problem:
    """Trial ``trial`` of the localization test run of built-in world ``seed``
    (:func:`~spcoa_jax.world.scenario.make_test_trial`)."""
    return trial_problem(make_test_trial(world, seed, trial), beam_stride)


def data_problem(path: str | Path, short_readings: bool = False,
                 distance_filter: bool = False, tracking: bool = False,
                 data: SpCoData | None = None) -> Problem:
    """The stream of the SpCoDataset folder ``path`` (``data``: the folder already loaded;
    SIGVerseV2's: true poses exact at teaching steps),
    with the preset's sensor model (:data:`~spcoa_jax.localize.presets.SIGVERSE_V2`): the
    likelihood field with beam skipping, or with ``short_readings`` the likelihood field with
    short readings and no skipping, or with ``distance_filter`` those behind the distance
    filter; its scans tempered and its α scaled as the preset says for global runs, or with
    ``tracking`` for runs from the known start pose."""
    data = load_spcodataset(path) if data is None else data
    if data.stream is None or data.grid is None:
        raise SpcoaError("the dataset has no stream_data/ and map to localize on", path=path)
    names = [data.place_names[label][0] for label in np.asarray(data.labels)]
    spoken = tuple(held_out_sentence(syllables_to_kana(romaji_to_syllables(n))) for n in names)
    preset = SIGVERSE_V2
    run = preset.tracking if tracking else preset.global_localization
    sensor = sigverse_fitted_sensor(data.sensor)
    if short_readings or distance_filter:
        short = preset.short_readings
        field = likelihood_field(data.grid, sensor, field_params(short.likelihood_field))
        model = ShortReadings(field, range_lookup(data.grid, sensor),
                              short_params(short.z_short, short.lambda_short, short.range_bias))
        if distance_filter:
            model = DistanceFilter(model, jnp.float32(preset.distance_filter.threshold))
    else:
        params = field_params(preset.likelihood_field)
        model = beam_skip(likelihood_field(data.grid, sensor, params), params,
                          *preset.beam_skip)
    return Problem(data.grid, sensor, Tempered(model, jnp.float32(run.scan_weight)),
                   make_noise(*(run.noise_scale * a for a in preset.motion.alpha)), data.stream,
                   np.asarray(data.teach_steps), np.ones(data.stream.u.shape[0], bool), spoken)


def tuned(problem: Problem, *, scan_weight: float | None = None,
          noise_scale: float | None = None, min_explained: float | None = None) -> Problem:
    """``problem`` with its scan weight (:class:`sensor.Tempered`), its odometry noise α scaled by
    ``noise_scale``, or beam skipping's ``min_explained`` replaced (None keeps a setting): the
    knobs of ``spcoa localize --scan-weight / --noise-scale / --min-explained``, for exploring
    a dataset's setting on seeds apart from the reported ones."""
    if scan_weight is not None:
        if not scan_weight > 0:
            raise SpcoaError(f"a scan weight must be > 0, got {scan_weight}", key="scan_weight")
        problem = problem._replace(model=Tempered(_untempered(problem.model),
                                                  jnp.float32(scan_weight)))
    if noise_scale is not None:
        if not noise_scale > 0:
            raise SpcoaError(f"a noise scale must be > 0, got {noise_scale}", key="noise_scale")
        problem = problem._replace(noise=OdometryNoise(problem.noise.alpha * noise_scale))
    if min_explained is not None:
        skipping = _untempered(problem.model)
        if not isinstance(skipping, BeamSkip):
            raise SpcoaError("min_explained is beam skipping's; this problem skips no beams "
                             "(a built-in world, or short readings)", key="min_explained")
        if not 0.0 <= min_explained <= 1.0:
            raise SpcoaError(f"min_explained must be in [0, 1], got {min_explained}", key="min_explained")
        model = skipping._replace(min_explained=jnp.float32(min_explained))
        if isinstance(problem.model, Tempered):
            model = problem.model._replace(model=model)
        problem = problem._replace(model=model)
    return problem


def _untempered(model: SensorModel) -> SensorModel:
    """The model inside a :class:`sensor.Tempered`, or ``model`` itself."""
    return model.model if isinstance(model, Tempered) else model


def sigverse_fitted_sensor(sensor: RangeSensor) -> RangeSensor:
    """The dataset's beam order (beam 0 on the left) with the calibrated fan and offset."""
    fan = SIGVERSE_V2.sensor
    half = np.deg2rad(fan.fov_deg) / 2
    angles = np.deg2rad(fan.centre_deg) + np.linspace(half, -half, sensor.angles.shape[0])
    return sensor._replace(angles=jnp.asarray(angles, jnp.float32),
                           offset=jnp.asarray([fan.offset_m, 0.0], jnp.float32))


def arrays_only(problem: Problem) -> Problem:
    """The problem without its host-side text, ready to pass to jitted code."""
    return problem._replace(test_sentences=None)


def pad(problem: Problem, steps: int) -> Problem:
    """Extend the stream to ``steps`` with steps that change nothing: no motion (the motion
    noise vanishes with it) and max-range scans (the likelihood field gives every particle the
    same weight for them)."""
    extra = steps - problem.stream.u.shape[0]
    if extra == 0:
        return problem
    s = problem.stream
    stream = Stream(jnp.concatenate([s.u, jnp.zeros((extra, 3), s.u.dtype)]),
                    jnp.concatenate([s.z, jnp.full((extra, s.z.shape[1]), problem.sensor.max_range)]),
                    jnp.concatenate([s.x_true, jnp.repeat(s.x_true[-1:], extra, 0)]), s.x0)
    return problem._replace(stream=stream, valid=np.concatenate([problem.valid, np.zeros(extra, bool)]))


def padded_steps(steps: int) -> int:
    """The stream length a run of ``steps`` steps is computed at: ``steps`` rounded up to an
    eighth of the power of two below it (5,585 → 5,632; at most 1/8 more work). A run's padding
    then depends on its own length only, so its numbers do not change with the runs batched
    beside it (the no-op steps renormalize the weights and feed the smoother, which moves last
    bits), and runs of similar length still share one compiled program."""
    q = 1 << max(0, int(steps).bit_length() - 4)
    return -(-int(steps) // q) * q


def stack(problems: list[Problem], steps: int | None = None) -> Problem:
    """One batched Problem (leading trial axis) from problems with the same map shape, every
    stream padded to ``steps`` (default: the longest)."""
    steps = max(p.stream.u.shape[0] for p in problems) if steps is None else steps
    padded = [pad(p, steps) for p in problems]
    teach = [p.teach_steps for p in padded]
    if len({t.shape for t in teach}) != 1:
        raise ValueError("trials must have the same number of teaching events to be stacked")
    arrays = [p._replace(teach_steps=None, valid=None, test_sentences=None) for p in padded]
    batched = jax.tree.map(lambda *xs: jnp.stack(xs), *arrays)
    return batched._replace(teach_steps=np.stack(teach), valid=np.stack([p.valid for p in padded]),
                            test_sentences=[p.test_sentences for p in padded])


def length_groups(problems: list[Problem]) -> list[tuple[np.ndarray, Problem]]:
    """(indices, batch) per group of ``problems`` that pad to one :func:`padded_steps` (of each
    one's own length) and hear as many utterances: the batches a run's numbers do not depend
    on the company of (with :func:`~spcoa_jax.rows.run_rows`' fixed width)."""
    groups: dict[tuple[int, int], list[int]] = {}
    for k, p in enumerate(problems):
        key = (padded_steps(p.stream.u.shape[0]), len(np.atleast_1d(p.teach_steps)))
        groups.setdefault(key, []).append(k)
    return [(np.array(ks), stack([problems[k] for k in ks], steps))
            for (steps, _), ks in groups.items()]


def scatter_rows(n: int, parts) -> np.ndarray:
    """[n, T, ...] from (indices, rows [k, T_g, ...]) per group, each group's rows zero-padded
    to the longest T_g."""
    parts = [(idx, np.asarray(rows)) for idx, rows in parts]
    steps = max(rows.shape[1] for _, rows in parts)
    first = parts[0][1]
    out = np.zeros((n, steps, *first.shape[2:]), first.dtype)
    for idx, rows in parts:
        out[idx, :rows.shape[1]] = rows
    return out
