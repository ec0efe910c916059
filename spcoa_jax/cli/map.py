"""``spcoa map``: an occupancy grid map from a laser log's scans at its reference poses,
written as a ROS map_server map (YAML + PGM) that ``spcoa localize --map`` reads back."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

from spcoa_jax.atomic import write_atomic
from spcoa_jax.cli.log_args import add_log_options, add_log_sources, load_log, log_report
from spcoa_jax.errors import SpcoaError
from spcoa_jax.localize.presets import LASER_LOG
from spcoa_jax.logs.laser_log import has_reference, log_sensor
from spcoa_jax.robot.grid import free_mask, occupied_mask
from spcoa_jax.robot.mapping import MapSettings, build_map
from spcoa_jax.world.ros_map import write_ros_map


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_log_sources(parser.add_mutually_exclusive_group(required=True))
    parser.add_argument("--out", required=True, help="folder for map.yaml, map.pgm, map.json")
    parser.add_argument("--resolution", type=float, default=LASER_LOG.map.resolution,
                        help=f"metres a cell (default {LASER_LOG.map.resolution:g})")
    parser.add_argument("--trace-range", type=float, default=LASER_LOG.map.trace_range,
                        help="trace each beam this far at most, metres (default "
                             f"{LASER_LOG.map.trace_range:g})")
    add_log_options(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON line (the default)")


def main(args: argparse.Namespace) -> int:
    log = load_log(args)
    if not has_reference(log):
        raise SpcoaError("a map needs a reference pose at every scan (a CARMEN log's corrected "
                         "poses, or a bag's tf from --map-frame to --base-frame)", path=log.path)
    settings = MapSettings(resolution=args.resolution, trace_range=args.trace_range)
    t0 = time.perf_counter()
    grid = jax.block_until_ready(build_map(log.pose, log.ranges, log_sensor(log), settings))
    seconds = time.perf_counter() - t0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    yaml_path = write_ros_map(grid, out / "map.yaml", occupied_thresh=settings.occupied_thresh,
                              free_thresh=settings.free_thresh)
    h, w = grid.shape
    result = {**log_report(log), "map": str(yaml_path), "resolution": args.resolution,
              "trace_range_m": args.trace_range, "cells": [h, w],
              "size_m": [round(w * args.resolution, 3), round(h * args.resolution, 3)],
              "free_cells": int(free_mask(grid, settings.free_thresh).sum()),
              "occupied_cells": int(occupied_mask(grid, settings.occupied_thresh).sum()),
              "seconds": seconds}
    write_atomic(out / "map.json", json.dumps(result).encode())
    print(json.dumps(result))
    return 0
