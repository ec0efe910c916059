"""``spcoa calibrate``: fit the sensor and motion models to a stream whose poses are known (a
built-in world's trial, a dataset's teaching steps, or a laser log's reference poses) and print the fitted values."""

from __future__ import annotations

import argparse
import json

from spcoa_jax.cli.log_args import (
    add_log_options,
    add_log_sources,
    load_log,
    log_path,
    log_report,
)
from spcoa_jax.errors import SpcoaError
from spcoa_jax.localize.calibrate import (
    calibrate,
    dataset_calibration_data,
    log_calibration_data,
    world_calibration_data,
)
from spcoa_jax.world.ros_map import read_ros_map
from spcoa_jax.world.spcodataset import UNITS, load_spcodataset, position_report


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--world", choices=["room", "floor"], help="a built-in world trial (exact poses)")
    source.add_argument("--data", help="a SpCoDataset folder with stream_data/ (e.g. SIGVerseV2)")
    add_log_sources(source)  # on --map, fitted at its reference poses
    parser.add_argument("--map", help="with --log: the map_server YAML (e.g. from 'spcoa map')")
    parser.add_argument("--units", choices=UNITS,
                        help="with --data: unit of the positions (default: the layout's)")
    parser.add_argument("--seed", type=int, default=0, help="trial of the built-in world (default 0)")
    parser.add_argument("--steps", type=int, default=500, help="Adam steps per fit (default 500)")
    parser.add_argument("--scans", type=int, default=1000,
                        help="scans for the sensor fit, evenly spread (default 1000); with --data "
                             "the teaching steps are used unless --track is given")
    parser.add_argument("--track", action="store_true",
                        help="with --data: fit on the interpolated track at every step instead of "
                             "at the teaching steps only (biased, see localize/calibrate.py)")
    parser.add_argument("--fov-deg", type=float, default=None,
                        help="initial field of view (default: the source's sensor)")
    parser.add_argument("--short", action="store_true",
                        help="fit the likelihood field with short readings (z_short, lambda_short "
                             "with the rest; sensor.ShortReadings)")
    parser.add_argument("--range-bias", type=float, default=0.0,
                        help="with --short: metres past the cast range where the short readings "
                             "end (ShortParams.range_bias, not fitted; default 0)")
    add_log_options(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON line (the default output)")


def main(args: argparse.Namespace) -> int:
    positions = {}
    if args.world:
        data = world_calibration_data(args.world, args.seed)
    elif log_path(args):
        if not args.map:
            raise SpcoaError("--log and --bag need --map (a map_server YAML, e.g. from "
                             "'spcoa map')")
        log = load_log(args)
        positions = log_report(log)
        data = log_calibration_data(log, read_ros_map(args.map))
    else:
        dataset = load_spcodataset(args.data, units=args.units)
        positions = position_report(dataset)
        data = dataset_calibration_data(args.data, track=args.track, data=dataset)
    fitted = calibrate(data, steps=args.steps, scans=args.scans, fov_deg=args.fov_deg,
                       short=args.short, range_bias=args.range_bias)
    source = args.world or str(args.data or log_path(args))
    print(json.dumps({"source": source, **positions, **fitted}))
    return 0
