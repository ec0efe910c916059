"""``spcoa run CONFIG [--trials N] [--out DIR] [--set key=value ...]``: run or resume a sweep."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from spcoa_jax.experiments.config import DEV_FIRST_TRIAL, load_config, with_value
from spcoa_jax.experiments.results import POSITIONS
from spcoa_jax.experiments.runner import run_experiment


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", help="a TOML config (configs/room.toml, ...)")
    parser.add_argument("--trials", type=int, help="override experiment.trials")
    parser.add_argument("--out", help="result folder (default experiment.out)")
    parser.add_argument("--dev", action="store_true",
                        help="run the development trials (from trial "
                             f"{DEV_FIRST_TRIAL}, into experiment.out + '-dev'), where settings "
                             "are chosen, instead of the evaluation trials reported on")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a config key, e.g. gibbs.chains=256")
    parser.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON line")


def main(args: argparse.Namespace) -> int:
    config = load_config(args.config, args.overrides)
    if args.trials is not None:
        config = with_value(config, "experiment.trials", args.trials, where="--trials")
    if args.dev:
        config = with_value(config, "experiment.first_trial", DEV_FIRST_TRIAL, where="--dev")
    out = args.out or config.experiment.out + ("-dev" if args.dev else "")
    try:
        summary = run_experiment(config, out, progress=not args.quiet)
    except KeyboardInterrupt:
        print(f"\nspcoa run: interrupted; rerun the same command to resume into {out}",
              file=sys.stderr)
        return 130
    printed = {"out": str(out), "summary": summary}
    positions = Path(out) / POSITIONS
    if positions.exists():  # a dataset run: the unit its positions were read in, their extent
        printed["positions"] = json.loads(positions.read_text())
    print(json.dumps(printed, ensure_ascii=False))
    return 0
