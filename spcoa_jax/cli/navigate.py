"""``spcoa navigate``: plan a path to a spoken place name over concepts ``spcoa learn --out``
saved (SpCoNavi's planner: exact Viterbi over the grid, or A* to the most probable goal), or,
with ``--evaluate``, score every true place name of a dataset from a few starts."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from spcoa_jax.concepts.store import load_theta
from spcoa_jax.errors import SpcoaError
from spcoa_jax.navigate.costmap import CLEARANCE, INFLATION, TRAVEL, CostSettings, nav_grid
from spcoa_jax.navigate.evaluate import RADIUS, evaluate
from spcoa_jax.navigate.plan import HORIZON, METHODS, TOLERANCE, plan_paths
from spcoa_jax.navigate.store import save_navigation
from spcoa_jax.speech.openfst import SYMBOLS_FILE, read_openfst, read_symbols
from spcoa_jax.speech.reading import read_words, text_syllables
from spcoa_jax.world.ros_map import read_ros_map
from spcoa_jax.world.spcodataset import load_spcodataset, read_map


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--theta", required=True, type=Path,
                        help="the folder 'spcoa learn --out' wrote (theta.npz, theta.json)")
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--map", type=Path, help="a ROS map (map.yaml and its image)")
    where.add_argument("--data", type=Path, help="a dataset folder whose map is used (its units)")
    said = parser.add_mutually_exclusive_group(required=True)
    said.add_argument("--say", help="the command as text: kana or romaji (e.g. 'kiqchiN')")
    said.add_argument("--lattice", type=Path,
                      help="the command as recognized: an OpenFST text lattice (isyms.txt "
                           "beside it is read where present), read with the learned words")
    said.add_argument("--evaluate", action="store_true",
                      help="with --data: every true place name from --starts starts, said as "
                           "written and as the simulated recognizer hears it")
    parser.add_argument("--start", nargs=2, type=float, metavar=("X", "Y"),
                        help="start position in metres, in the map's frame")
    parser.add_argument("--heading", type=float, default=0.0,
                        help="start heading (rad): recorded; the grid planner moves on cells")
    parser.add_argument("--horizon", type=int, default=HORIZON,
                        help="steps T of a Viterbi path (default: enough to reach every free "
                             "cell, 1.5 × the hops to the farthest)")
    parser.add_argument("--method", default="viterbi", choices=METHODS)
    parser.add_argument("--connectivity", type=int, default=8, choices=(4, 8))
    parser.add_argument("--resolution", type=float, default=0.1,
                        help="planning cell size (m); the map is coarsened to it")
    parser.add_argument("--travel", type=float, default=TRAVEL, help="nats per metre travelled")
    parser.add_argument("--inflation", type=float, default=INFLATION,
                        help="extra cost factor of a step beside an obstacle")
    parser.add_argument("--clearance", type=float, default=CLEARANCE,
                        help="metres from obstacles beyond which a step is not inflated")
    parser.add_argument("--tolerance", type=float, default=TOLERANCE,
                        help="metres within which a goal counts as reached (widens each Σ_k)")
    parser.add_argument("--starts", type=int, default=5, help="--evaluate: start positions")
    parser.add_argument("--seed", type=int, default=0, help="--evaluate: starts and recognition")
    parser.add_argument("--radius", type=float, default=RADIUS,
                        help="--evaluate: metres from the place's teaching positions that count")
    parser.add_argument("--out", type=Path, help="folder for the plan (spcoa plot draws it)")
    parser.add_argument("--json", action="store_true", help="print one JSON line")


def _map(args):
    if args.map is not None:
        return read_ros_map(args.map), None
    grid, _ = read_map(args.data)
    if grid is None:
        raise SpcoaError("the dataset has no map (map/MAP_bm.csv or a ROS map/*.yaml)",
                         path=args.data)
    return grid, load_spcodataset(args.data) if args.evaluate else None


def _heard(args):
    """The command as syllables or a lattice, and what was said."""
    if args.say is not None:
        return text_syllables(args.say, "--say"), args.say
    symbols_path = args.lattice.parent / SYMBOLS_FILE
    symbols = read_symbols(symbols_path) if symbols_path.is_file() else None
    return read_openfst(args.lattice, symbols), str(args.lattice)


def main(args: argparse.Namespace) -> int:
    theta, vocab, _, meta = load_theta(args.theta)
    grid, data = _map(args)
    nav = nav_grid(grid, args.resolution, CostSettings(args.travel, args.inflation, args.clearance))
    if args.evaluate:
        if data is None or data.labels is None or not any(data.place_names):
            raise SpcoaError("--evaluate needs --data with labels and place names", key="evaluate")
        result = {
            kind: evaluate(theta, vocab, nav, data.x, data.labels, data.place_names,
                           starts=args.starts, seed=args.seed, noisy=noisy, method=args.method,
                           horizon=args.horizon, radius=args.radius,
                           counts=meta.get("word_counts"), tolerance=args.tolerance)
            for kind, noisy in (("written", False), ("recognized", True))}
        result = {"theta": str(args.theta), "data": str(args.data), **result}
        print(json.dumps(result, ensure_ascii=False))
        return 0
    if args.start is None:
        raise SpcoaError("expected --start X Y (metres, the map's frame)", key="start")
    heard, said = _heard(args)
    words = read_words(heard, vocab, meta.get("word_counts"))
    O = np.bincount(words, minlength=len(vocab)).astype(np.float32)
    (plan,), seconds, horizon = plan_paths(theta, vocab, nav, args.start, O[None],
                                           method=args.method, horizon=args.horizon,
                                           connectivity=args.connectivity,
                                           tolerance=args.tolerance)
    heard_words = [vocab[j] for j in words]
    result = {"said": said, "words": heard_words, "goal_concept": plan.goal_concept,
              "name": plan.name, "path": np.round(plan.path.astype(np.float64), 3).tolist(),
              "length_m": round(plan.length_m, 3), "log_likelihood": plan.log_likelihood,
              "cost": plan.cost, "seconds": seconds, "method": args.method,
              "horizon": horizon, "start": list(args.start), "heading": args.heading,
              "resolution": round(nav.resolution, 6), "tolerance": args.tolerance}
    if not heard_words:
        result["warning"] = "no learned word was heard: the goal is where any place is"
    if args.out is not None:
        save_navigation(args.out, nav, theta, plan, result)
        result["out"] = str(args.out)
    print(json.dumps(result, ensure_ascii=False))
    return 0
