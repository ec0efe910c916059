"""``spcoa localize``: MCL with fixed-lag smoothing on a built-in world, a dataset stream or a
real robot's laser log, and concept-aided MCL (the paper's Algorithm 2) against plain MCL with common random numbers."""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp

from spcoa_jax.cli.log_args import (
    add_log_options,
    add_log_sources,
    load_log,
    log_path,
    log_report,
    read_json,
)
from spcoa_jax.concepts.store import load_theta
from spcoa_jax.errors import SpcoaError
from spcoa_jax.localize.concept_mcl import speech_evidence
from spcoa_jax.localize.log_run import (
    LOG_GLOBAL_PARTICLES,
    LOG_LAG,
    LOG_PARTICLES,
    SENSORS,
    calibrated_preset,
    log_problem,
    log_summary,
    run_log,
    save_log_run,
)
from spcoa_jax.localize.mcl import MCLConfig
from spcoa_jax.localize.presets import CONCEPT_MCL, LASER_LOG, SIGVERSE_V2
from spcoa_jax.localize.problem import data_problem, tuned, world_problem, world_test_problem
from spcoa_jax.localize.run import localize_rows, summarize
from spcoa_jax.world.ros_map import read_ros_map
from spcoa_jax.world.spcodataset import UNITS, load_spcodataset, position_report


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--world", choices=["room", "floor"], help="a built-in world (one trial per seed)")
    source.add_argument("--data", help="a SpCoDataset folder with stream_data/ (e.g. SIGVerseV2)")
    add_log_sources(source)  # localized on --map, its reference poses the truth
    parser.add_argument("--map", help="with --log: the map_server YAML to localize on (e.g. "
                                      "'spcoa map --out DIR' wrote DIR/map.yaml)")
    parser.add_argument("--out", help="with --log: folder for log_run.json and log_run.npz "
                                      "(the trajectories 'spcoa plot' draws)")
    parser.add_argument("--sensor", choices=SENSORS, default="field",
                        help="with --log: weight scans by the likelihood field (default) or the "
                             "ray-cast beam model (max-range and short readings in its mixture; "
                             "slower)")
    parser.add_argument("--calibration", metavar="JSON",
                        help="with --log: the field and α that 'spcoa calibrate --log' printed "
                             "(saved to a file) instead of the preset's")
    parser.add_argument("--units", choices=UNITS,
                        help="with --data: unit of the positions (default: the layout's)")
    parser.add_argument("--global", dest="global_start", action="store_true",
                        help="start from particles uniform over free space (global localization)")
    parser.add_argument("--particles", type=int,
                        help=f"M (default 1000, as in the paper; with --log {LOG_PARTICLES}, "
                             f"and {LOG_GLOBAL_PARTICLES} with --log --global)")
    parser.add_argument("--seeds", type=int, default=1, help="independent trials (default 1)")
    parser.add_argument("--seed-offset", type=int, default=0,
                        help="first seed (explore settings on seeds apart from the reported ones)")
    parser.add_argument("--lag", type=int,
                        help=f"fixed-lag smoother lag in steps (default 100; with --log {LOG_LAG}, "
                             "no smoothing)")
    parser.add_argument("--short-readings", action="store_true",
                        help="with --data: weight scans by the likelihood field with short "
                             "readings (ray-cast table, no beam skipping) instead of the default")
    parser.add_argument("--distance-filter", action="store_true",
                        help="with --data: weight scans by the likelihood field with short "
                             "readings, leaving out for every particle the beams more probably "
                             "caused by unmapped things than by the map under the predicted "
                             "belief (Fox et al. 1999's distance filter; sensor.DistanceFilter)")
    parser.add_argument("--resampler", default="systematic",
                        choices=["systematic", "stratified", "multinomial", "residual"])
    parser.add_argument("--concepts", help="a folder saved by 'spcoa learn --out': localize with "
                        "the learned concepts, hearing the held-out place-name utterance at "
                        "each teaching step (the paper's Algorithm 2)")
    parser.add_argument("--test-run", action="store_true",
                        help="with --world: the paper's localization test (§V-C), one visit to "
                        "each place of world --world-seed on a route shared by all trials; "
                        "the trials differ in their sensor noise and MCL keys")
    parser.add_argument("--world-seed", type=int, default=0,
                        help="the world of --test-run (that of 'spcoa learn --world' seed 0)")
    parser.add_argument("--ess-threshold", type=float, default=MCLConfig().ess_threshold,
                        help="resample when ESS < this fraction of M (1.0: every step, as the paper)")
    parser.add_argument("--inject", default="none", choices=["none", "uniform", "local"],
                        help="augmented MCL's random-particle injection (MCLConfig.inject)")
    parser.add_argument("--concept-proposal", type=float, default=0.0, metavar="FRACTION",
                        help="with --concepts: at each utterance also replace up to this "
                        "fraction of the particles (all of it when the cloud is away from where "
                        "the name says, none when it is there) by draws from p(x | O_t, Θ) "
                        "(sensor resetting; 0: the paper's Algorithm 2 reweighting only)")
    parser.add_argument("--speech-likelihood", default="conditional", choices=["conditional", "joint"],
                        help="with --concepts: weight particles at a name by p(O_t | x, Θ) "
                        "(conditional, the default) or by eq. 23 as printed, p(O_t, x | Θ), "
                        "which also pulls the cloud onto the teaching positions at every name")
    parser.add_argument("--speech-epsilon", type=float, default=CONCEPT_MCL.speech.epsilon,
                        metavar="EPS",
                        help="with --concepts: probability that a heard name is misrecognized "
                        "and says nothing of the place (weight (1-ε) p(O_t | x, Θ) + ε p(O_t | Θ); "
                        f"default {CONCEPT_MCL.speech.epsilon})")
    parser.add_argument("--baseline", action="store_true",
                        help="with --concepts: also run plain MCL with the same keys and report "
                        "it under 'plain'")
    parser.add_argument("--scan-weight", type=float, metavar="W",
                        help="weight of a scan's log-likelihood instead of the setting's "
                        f"(SIGVerseV2: {SIGVERSE_V2.tracking.scan_weight:g} from the known pose, "
                        f"{SIGVERSE_V2.global_localization.scan_weight:g} with --global; "
                        "built-in: 1)")
    parser.add_argument("--noise-scale", type=float, metavar="S",
                        help="multiply the setting's odometry noise α1..α4 by S")
    parser.add_argument("--min-explained", type=float, metavar="F",
                        help="with --data: beam skipping's threshold (skip a beam that fewer than "
                        "this fraction of the particles explain; default "
                        f"{SIGVERSE_V2.beam_skip.min_explained:g})")
    add_log_options(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON line (the default output)")


def main(args: argparse.Namespace) -> int:
    if log_path(args):
        return log_main(args)
    if args.map or args.out:
        raise SpcoaError("--map and --out go with --log or --bag")
    args.particles = args.particles or 1000
    args.lag = 100 if args.lag is None else args.lag
    root = jax.random.key(0)
    seeds = range(args.seed_offset, args.seed_offset + args.seeds)
    keys = jax.vmap(lambda s: jax.random.fold_in(root, s))(jnp.arange(seeds.start, seeds.stop))
    config = MCLConfig(resampler=args.resampler, ess_threshold=args.ess_threshold, lag=args.lag,
                       inject=args.inject)
    if not 0.0 <= args.speech_epsilon < 1.0:
        raise SpcoaError(f"--speech-epsilon must be in [0, 1), got {args.speech_epsilon}")
    if (args.short_readings or args.distance_filter) and not args.data:
        raise SpcoaError("--short-readings and --distance-filter need --data (the built-in "
                         "worlds use the plain field)")
    static = dict(num_particles=args.particles, config=config,
                  global_start=args.global_start, concept_proposal=args.concept_proposal)
    theta, vocab, word_weights, positions = None, (), None, {}
    if args.concepts:
        theta, vocab, _, meta = load_theta(args.concepts)
        word_weights = meta.get("word_weights")
    if args.world and args.test_run:
        problems = [world_test_problem(args.world, args.world_seed, trial) for trial in seeds]
    elif args.world:
        problems = [world_problem(args.world, seed) for seed in seeds]
    else:  # one recorded stream: the trials differ only in their keys
        data = load_spcodataset(args.data, units=args.units)
        positions = position_report(data)
        problems = [data_problem(args.data, short_readings=args.short_readings,
                                 distance_filter=args.distance_filter,
                                 tracking=not args.global_start, data=data)] * args.seeds
    knobs = dict(scan_weight=args.scan_weight, noise_scale=args.noise_scale,
                 min_explained=args.min_explained)
    problems = [tuned(p, **knobs) for p in problems]
    evidence = None
    if theta is not None:
        evidence = speech_evidence(theta, args.speech_epsilon,
                                   args.speech_likelihood == "conditional")
    teach_steps = [p.teach_steps for p in problems]
    runs = localize_rows(keys, problems, evidence, vocab, word_weights, **static)
    result = {"source": args.world or str(args.data), "global": args.global_start,
              "particles": args.particles, "lag": args.lag, "ess_threshold": args.ess_threshold,
              "inject": args.inject, "concept_proposal": args.concept_proposal,
              "speech_likelihood": args.speech_likelihood, "speech_epsilon": args.speech_epsilon,
              "test_run": bool(args.world and args.test_run), "concepts": args.concepts,
              "seed_offset": args.seed_offset, **positions,
              **{k: v for k, v in knobs.items() if v is not None},
              **summarize(*runs, teach_steps)}
    if theta is not None and args.baseline:
        # the same keys: plain and concept-aided MCL see the same motion and resampling draws
        # until the first utterance (common random numbers)
        result["plain"] = summarize(*localize_rows(keys, problems, **static), teach_steps)
    print(json.dumps(result))
    return 0



def log_main(args: argparse.Namespace) -> int:
    """``--log``: MCL over a real log's scans on ``--map``, errors against its reference poses."""
    if not args.map:
        raise SpcoaError("--log and --bag need --map (a map_server YAML, e.g. from "
                         "'spcoa map')")
    if args.concepts or args.test_run:
        raise SpcoaError("--concepts and --test-run are not for --log runs")
    log = load_log(args)
    grid = read_ros_map(args.map)
    preset = LASER_LOG
    if args.calibration:
        preset = calibrated_preset(read_json(args.calibration), preset, args.calibration)
    run = "tracking" if not args.global_start else "global_localization"
    knobs = {k: v for k, v in (("scan_weight", args.scan_weight),
                               ("noise_scale", args.noise_scale)) if v is not None}
    preset = preset._replace(**{run: getattr(preset, run)._replace(**knobs)})
    problem = log_problem(log, grid, preset, tracking=not args.global_start,
                          sensor_model=args.sensor)
    args.lag = LOG_LAG if args.lag is None else args.lag
    config = MCLConfig(resampler=args.resampler, ess_threshold=args.ess_threshold, lag=args.lag,
                       inject=args.inject)
    particles = args.particles or (LOG_GLOBAL_PARTICLES if args.global_start else LOG_PARTICLES)
    seeds = range(args.seed_offset, args.seed_offset + args.seeds)
    keys = [jax.random.fold_in(jax.random.key(0), s) for s in seeds]
    runs = run_log(keys, problem, num_particles=particles, config=config,
                   global_start=args.global_start)
    result = {**log_report(log), "map": args.map, "global": args.global_start,
              "particles": particles, "lag": args.lag,
              "beams_weighted": int(problem.sensor.angles.shape[0]),
              "sensor": args.sensor, "calibration": args.calibration, **knobs,
              **log_summary(log, runs, seeds, args.global_start)}
    if args.out:
        save_log_run(args.out, grid, log, runs[0], result)
    print(json.dumps(result))
    return 0
