"""A localization problem: everything one MCL run needs, from a built-in world or a dataset.

Problems of one source share shapes (after :func:`stack` pads the streams), so a batch of
trials runs as one ``vmap`` of :func:`spcoa_jax.localize.mcl.mcl`.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.robot.motion import OdometryNoise, make_noise
from spcoa_jax.robot.sensor import (DistanceFilter, LikelihoodFieldParams, RangeLookup,
                                       RangeSensor, ShortParams, ShortReadings, Tempered, beam_skip,
                                       likelihood_field, likelihood_field_params, range_lookup,
                                       short_params)
from spcoa_jax.robot.grid import OccupancyGrid
from spcoa_jax.world.stream import Stream

# Fitted to SIGVerseV2's own stream by ``spcoa calibrate --data`` (localize/calibrate.py: the
# 90 teaching scans, whose positions are exact, at the loader's headings there, and the odometry
# over the gaps between them): the dataset's sensor geometry is undocumented, so these are its
# measured parameters. α1 and α4 are not identifiable from the gaps (standard error 1.4 and 1.0
# times the value) and are kept as fitted.
SIGVERSE_LF = dict(z_hit=0.525, z_rand=0.237, z_max=0.239, sigma_hit=0.0353)
SIGVERSE_FOV_DEG, SIGVERSE_CENTRE_DEG, SIGVERSE_OFFSET_M = 49.32, 0.70, 0.018
SIGVERSE_NOISE = (0.0013, 0.0141, 0.0027, 0.0004)
# SIGVerseV2's map lacks what its sensor sees most (table tops, the kitchen counter 0.45 m in
# front of the mapped wall, the TV stand): a beam that fewer than 70 % of the particles explain
# (endpoint within 7.6 cm of a mapped obstacle, where the fitted field's log-density is 0) is
# skipped. Never forced back on: whole scans of unmapped furniture are common there, and the
# forced full update is what pulled the filter off (mean error 3.9 m with amcl's 0.9 vs 0.72 m
# without, seed 0). Chosen on seed 0 of the stream, among min_explained 0.3 / 0.5 / 0.7, and
# kept when rechecked against the exact truth at the teaching steps with the calibration and
# weight below (seeds 0-1, error 0.270 / 0.258 / 0.279 m for 0.5 / 0.7 / 0.9).
SIGVERSE_BEAM_SKIP = dict(skip_distance=0.076, min_explained=0.7, max_skipped=1.0)
SIGVERSE_WEIGHT = 0.25
"""Weight of a SIGVerseV2 scan's log-likelihood (:class:`sensor.Tempered`): its 64 beams err
together (one unmapped counter or sofa, one heading error), and scored as independent they pull
the filter to where one scan happens to fit best. Chosen against the exact truth at the teaching
steps (as a user of the dataset can), seeds 0-1: mean teaching error 0.281 / 0.258 / 0.242 m
and teaching EAR 0.867 / 0.917 / 0.911 for weights 1, 1/4, 1/8 (1/8 spread 0.20-0.28 m between
the seeds); with the earlier calibration and its α divided by 4, 1/4 and 1/16 gave 0.300 and
0.289 m against 0.327 m for 1. This is the setting of a run that must find the robot (global
localization, Experiment I's test runs); one that starts from a known pose uses
:data:`SIGVERSE_TRACKING`."""
SIGVERSE_TRACKING = dict(noise_scale=0.5, weight=0.05)
"""SIGVerseV2 from a known start (``data_problem(tracking=True)``, ``spcoa localize`` without
``--global``): the calibrated α halved and the scans weighted 1/20, so the odometry holds the
cloud where scans of unmapped furniture would pull it away. With the setting above, 10,000
particles make the same 0.30 m error as 1,000 (the model's posterior, not the particle count),
and at teaching steps 2,379, 4,496 and 5,072 the true pose explains the scan far better than
the filter's mean (scan log-likelihood ~100 against ~-130): the cloud had been pulled off
between teachings and the scans alone did not bring it back; larger α makes it worse
(α x 4: 0.48 m).
Chosen by tracking error over the whole stream against the pseudo-truth, 1,000 particles, on
the keys ``jax.random.key(10..19)`` ("seeds 10-19" below), which the command does not use (its
seed s is ``fold_in(key(0), s)``; seeds 0-9 are kept for reporting). α scale x weight,
seeds 10-13: 1 x 1/4 0.281 m, 0.7 x 0.1 0.249, 0.5 x 0.15 0.346, 0.5 x 0.1 0.262, 0.5 x 0.07
0.202, 0.5 x 0.05 0.190, 0.5 x 0.035 0.253, 0.35 x 0.1 0.300, 0.25 x 0.1 0.212; seeds 10-19:
0.5 x 0.05 0.201 (EAR 0.976), 0.4 x 0.06 0.207 (0.976), 0.5 x 0.07 0.223 (0.946), 0.35 x 0.05
0.226 (0.935). The surface is rough (neighbours differ by 0.1 m): a good point, not a robust
optimum. ``spcoa localize --data … --seeds 10``: 0.209 m / EAR 0.970 (0.276 / 0.863 with the
global setting); with ``--seed-offset 10`` 0.194 m / 0.979. It is not used for global runs
because there it loses more than it gains: ``--global`` gave 0.94 m (one seed at 3.7 m; median
0.54) / EAR 0.749 against 0.59 m (median 0.52) / 0.715, and in Experiment I (10 trials) plain
MCL 0.730 m against 0.611 and concept-aided MCL with lattice words ahead of plain in EAR in only
3 of 10 trials."""
SIGVERSE_SHORT_LF = dict(z_hit=0.614, z_rand=0.111, z_max=0.276, sigma_hit=0.0355)
SIGVERSE_SHORT = dict(z_short=0.135, lambda_short=0.051, range_bias=0.15)
"""The likelihood field with short readings (:class:`sensor.ShortReadings`) on SIGVerseV2,
``data_problem(short_readings=True)``: z_short, λ_short and the field's weights fitted on the 90
teaching scans (:func:`calibrate.fit_short_sensor`, geometry as above, 500 Adam steps). The
returns at the exact teaching poses peak 7.4 cm *beyond* the cast range in every direction and
at every range (median of z - z* over |z - z*| < 0.25 m; 95th percentile 0.16 m): the map's
one-cell walls lie in front of the faces the sensor sees. So the short region ends 0.15 m past
z*, beyond that peak; ending it at z* (range_bias 0) lost the robot (2.0 m, dev seeds 100-101).
λ_short fits to almost 0: unmapped things are met at any range, not mostly near the robot.

Not the default. It does the job of beam skipping (the field alone without skipping: 2.19 m on
dev seeds 100-101) and where it keeps track it beats it (seeds 1-4: 0.15-0.22 m, EAR 0.88-0.96),
but at steps 1,472-1,482 the robot turns to face an unmapped object that fills 56-60 of the 64
beams where the map is open, and there it loses the robot in 3 of 10 seeds (2.8-3.3 m) and
half of it in 2 more: over seeds 0-9 mean error 1.20 m (median 0.49), EAR 0.66, against the
default's 0.274 m / 0.864. Neither beam skipping on top (0.25-0.36 m on seeds 0, 1, 3, 5-7),
local injection (augmented MCL, lost on seeds 0, 1, 5, 7) nor a scan weight of 1/8 (seed 7
still lost) made it reliable. All of this was measured with the global setting; with
:data:`SIGVERSE_TRACKING` (what ``spcoa localize --short-readings`` from the known pose now
uses) seeds 0-9 give 0.274 m / EAR 0.879 (six seeds at 0.17-0.21 m, seeds 3 and 7 at 0.52 and
0.60), against that setting's 0.209 m / 0.970 with beam skipping."""
SIGVERSE_DISTANCE_FILTER = 0.5
"""The threshold on P(short | z_b, bel) of :class:`sensor.DistanceFilter` on SIGVerseV2
(``data_problem(distance_filter=True)``): a beam goes when an unmapped cause is the more probable
one, the Bayes decision between the two causes at equal costs (Fox et al. used 0.99; with the
fitted mixture a reading in open space short of z* gets P(short) of only 0.55-0.57, so 0.99
would drop nothing).

Not the default: on the 10 seeds (0-9, batched, 1,000 particles) it tracks worse than beam
skipping. Where a seed keeps the robot it meets the target (threshold 0.5: seed 4 0.181 m /
EAR 0.934; threshold 0.3: seeds 3, 6, 7 at 0.166-0.216 m, seed 3 EAR 0.952) and it beats the
default at 2,000-2,500, 4,500-5,500 and 6,500 (the default's TV/sofa pulls), but the cloud
slips off in 1,290-1,470, before the unmapped object of 1,472-1,482, and does not come back:
0.5 gives 1.76 m / EAR 0.51 over seeds 0-9, 0.3 gives 0.91 m / 0.70 (default 0.276 m / 0.863).
With augmented MCL's local injection it is lost everywhere (threshold 0.3, per-beam evidence:
2.71 m; the default with the same injection: 0.40 m / 0.67). The scan weight matters most: at
threshold 0.3, weights 1/2, 1/4, 1/8 give 1.32, 0.91, 0.31 m (EAR 0.58, 0.70, 0.83); at 1/8
five seeds are at 0.18-0.19 m and the median is 0.24 m (default 0.276), but seeds 4, 7, 8 drift
to 0.49-0.63 m (all chosen on seeds 0-9). With :data:`SIGVERSE_TRACKING` (weight 1/20, α
halved; threshold 0.5): 0.649 m / EAR 0.688 over seeds 0-9, five seeds at 0.18-0.23 m and four
at 0.96-1.44 m."""
BUILTIN_LF = dict(z_hit=0.9, z_rand=0.1, z_max=0.05, sigma_hit=0.2)
# MCL weights the built-in worlds' scans by every 4th of their 64 beams: the likelihood field
# treats beams as independent, and 64 neighbouring beams are not, so the full scan makes the
# weights overconfident; with 16 the fixed-lag smoother improves on the filter (measured on
# room seeds 0-1: teaching error 2.13/2.00 cm filtered vs 1.94/1.97 cm smoothed at lag 100,
# while all 64 beams gave 1.66 vs 1.67 cm), as amcl's max_beams does for the same reason.
BUILTIN_BEAM_STRIDE = 4


class Problem(NamedTuple):
    """stream: the run; teach_steps [N]: stream steps of the teaching utterances;
    valid [T]: steps that are real (False on padding added by :func:`stack`);
    test_sentences: the held-out utterance (hiragana) spoken at each teaching step when
    localizing with learned concepts ("ここ わ ** だ よ", never used in learning);
    beam_skip: (skip_distance, min_explained, max_skipped) of :func:`sensor.beam_skip`, or None
    for the plain likelihood field; weight: [] the scan log-likelihood's weight
    (:class:`sensor.Tempered`), or None for 1; short: ``ShortParams`` of the short-reading
    component (:class:`sensor.ShortReadings`) and ranges: its ray-cast lookup table, or None
    for neither; distance_filter: [] with short readings, the threshold on P(short) of
    :class:`sensor.DistanceFilter`, or None for no filter (:func:`sensor_model` builds the model
    to use)."""

    grid: OccupancyGrid
    sensor: RangeSensor
    lf_params: LikelihoodFieldParams
    noise: OdometryNoise
    stream: Stream
    teach_steps: np.ndarray
    valid: np.ndarray
    test_sentences: tuple[str, ...]
    beam_skip: tuple | None = None
    weight: jnp.ndarray | None = None
    short: ShortParams | None = None
    ranges: RangeLookup | None = None
    distance_filter: jnp.ndarray | None = None


def sensor_model(problem: Problem):
    """The sensor model p(z_t | x_t) MCL weights ``problem``'s particles with."""
    model = likelihood_field(problem.grid, problem.sensor, problem.lf_params)
    if problem.distance_filter is not None and problem.short is None:
        raise ValueError("a Problem's distance filter works on short readings: set short too")
    if problem.short is not None:
        if problem.beam_skip is not None:
            raise ValueError("a Problem takes short readings or beam skipping, not both")
        model = ShortReadings(model, problem.ranges, problem.short)
        if problem.distance_filter is not None:
            model = DistanceFilter(model, problem.distance_filter)
    if problem.beam_skip is not None:
        model = beam_skip(model, problem.lf_params, *problem.beam_skip)
    if problem.weight is not None:
        model = Tempered(model, problem.weight)
    return model


def world_problem(world: str, seed: int, beam_stride: int = BUILTIN_BEAM_STRIDE) -> Problem:
    """Trial ``seed`` of a built-in world (generated; its true poses are exact), weighting
    every ``beam_stride``-th beam."""
    from spcoa_jax.world.layouts import held_out_sentence
    from spcoa_jax.world.scenario import make_trial

    trial = make_trial(world, seed)
    sensor = trial.sensor._replace(angles=trial.sensor.angles[::beam_stride])
    stream = trial.stream._replace(z=trial.stream.z[:, ::beam_stride])
    spoken = tuple(held_out_sentence(trial.world.names_kana[n]) for n in trial.teach_name)
    return Problem(trial.grid, sensor, likelihood_field_params(**BUILTIN_LF),
                   trial.odometry_noise, stream, trial.teach_steps,
                   np.ones(trial.stream.u.shape[0], bool), spoken)


def data_problem(path: str | Path, short_readings: bool = False,
                 distance_filter: bool = False, tracking: bool = False) -> Problem:
    """The stream of a SpCoDataset folder (SIGVerseV2's; true poses exact at teaching steps),
    weighted by the likelihood field with beam skipping, or with ``short_readings`` by the
    likelihood field with short readings (``SIGVERSE_SHORT``) and no skipping, or with
    ``distance_filter`` by those behind the distance filter (``SIGVERSE_DISTANCE_FILTER``).
    ``tracking``: for runs from the known start pose (:data:`SIGVERSE_TRACKING`)."""
    from spcoa_jax.speech.syllables import romaji_to_syllables, syllables_to_kana
    from spcoa_jax.world.layouts import held_out_sentence
    from spcoa_jax.world.spcodataset import load_spcodataset

    data = load_spcodataset(path)
    if data.stream is None:
        raise SpcoaError("the dataset has no stream_data/ to localize on", path=path)
    names = [data.place_names[label][0] for label in np.asarray(data.labels)]
    spoken = tuple(held_out_sentence(syllables_to_kana(romaji_to_syllables(n))) for n in names)
    sensor = sigverse_fitted_sensor(data.sensor)
    noise_scale, weight = ((SIGVERSE_TRACKING["noise_scale"], SIGVERSE_TRACKING["weight"])
                           if tracking else (1.0, SIGVERSE_WEIGHT))
    problem = Problem(data.grid, sensor, likelihood_field_params(**SIGVERSE_LF),
                      make_noise(*(noise_scale * a for a in SIGVERSE_NOISE)), data.stream,
                      np.asarray(data.teach_steps), np.ones(data.stream.u.shape[0], bool), spoken,
                      tuple(jnp.float32(SIGVERSE_BEAM_SKIP[k]) for k in
                            ("skip_distance", "min_explained", "max_skipped")),
                      jnp.float32(weight))
    if not (short_readings or distance_filter):
        return problem
    problem = problem._replace(lf_params=likelihood_field_params(**SIGVERSE_SHORT_LF), beam_skip=None,
                               short=short_params(**SIGVERSE_SHORT),
                               ranges=range_lookup(data.grid, sensor))
    if distance_filter:
        problem = problem._replace(distance_filter=jnp.float32(SIGVERSE_DISTANCE_FILTER))
    return problem


def tuned(problem: Problem, *, scan_weight: float | None = None,
          noise_scale: float | None = None, min_explained: float | None = None) -> Problem:
    """``problem`` with its scan weight (:class:`sensor.Tempered`), its odometry noise α scaled by
    ``noise_scale``, or beam skipping's ``min_explained`` replaced (None keeps a setting): the
    knobs of ``spcoa localize --scan-weight / --noise-scale / --min-explained``, for exploring
    a dataset's setting on seeds apart from the reported ones."""
    if scan_weight is not None:
        if not scan_weight > 0:
            raise SpcoaError(f"a scan weight must be > 0, got {scan_weight}", key="scan_weight")
        problem = problem._replace(weight=jnp.float32(scan_weight))
    if noise_scale is not None:
        if not noise_scale > 0:
            raise SpcoaError(f"a noise scale must be > 0, got {noise_scale}", key="noise_scale")
        problem = problem._replace(noise=OdometryNoise(problem.noise.alpha * noise_scale))
    if min_explained is not None:
        if problem.beam_skip is None:
            raise SpcoaError("min_explained is beam skipping's; this problem skips no beams "
                             "(a built-in world, or short readings)", key="min_explained")
        if not 0.0 <= min_explained <= 1.0:
            raise SpcoaError(f"min_explained must be in [0, 1], got {min_explained}", key="min_explained")
        skip_distance, _, max_skipped = problem.beam_skip
        problem = problem._replace(beam_skip=(skip_distance, jnp.float32(min_explained), max_skipped))
    return problem


def sigverse_fitted_sensor(sensor: RangeSensor) -> RangeSensor:
    """The dataset's beam order (beam 0 on the left) with the calibrated fan and offset."""
    half = np.deg2rad(SIGVERSE_FOV_DEG) / 2
    angles = np.deg2rad(SIGVERSE_CENTRE_DEG) + np.linspace(half, -half, sensor.angles.shape[0])
    return sensor._replace(angles=jnp.asarray(angles, jnp.float32),
                           offset=jnp.asarray([SIGVERSE_OFFSET_M, 0.0], jnp.float32))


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


def stack(problems: list[Problem]) -> Problem:
    """One batched Problem (leading trial axis) from problems with the same map shape."""
    steps = max(p.stream.u.shape[0] for p in problems)
    padded = [pad(p, steps) for p in problems]
    teach = [p.teach_steps for p in padded]
    if len({t.shape for t in teach}) != 1:
        raise ValueError("trials must have the same number of teaching events to be stacked")
    arrays = [p._replace(teach_steps=None, valid=None, test_sentences=None) for p in padded]
    batched = jax.tree.map(lambda *xs: jnp.stack(xs), *arrays)
    return batched._replace(teach_steps=np.stack(teach), valid=np.stack([p.valid for p in padded]),
                            test_sentences=[p.test_sentences for p in padded])
