"""``spcoa plot DIR``: the paper's figures from a ``spcoa run`` folder, the plan's figure from
a ``spcoa navigate --out`` folder, or a log run's from a ``spcoa localize --log --out`` folder,
one PNG each."""

from __future__ import annotations

import argparse
import json
import sys
import warnings

from spcoa_jax.plots import FIGURES, LOG_FIGURES, NAVIGATION_FIGURES, FigureSkipped, render


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", metavar="DIR", help="result folder written by 'spcoa run --out', "
                        "'spcoa navigate --out' or 'spcoa localize --log --out'")
    parser.add_argument("--out", help="folder for the PNGs (default DIR/figures)")
    parser.add_argument("--figure", action="append", choices=[*FIGURES, *NAVIGATION_FIGURES, *LOG_FIGURES],
                        metavar="NAME",
                        help="draw only this figure (repeatable), its missing inputs then being "
                             f"errors: {', '.join([*FIGURES, *NAVIGATION_FIGURES, *LOG_FIGURES])}")
    parser.add_argument("--trial", type=int, default=0, help="trial whose artifacts are shown")
    parser.add_argument("--condition", help="'<seg>/spcoa' shown by Figs. 4, 5, 11 "
                                            "(default: latticelm if present)")
    parser.add_argument("--dpi", type=int, default=150, help="PNG resolution (dots per inch)")
    parser.add_argument("--json", action="store_true", help="print one JSON line")


def main(args: argparse.Namespace) -> int:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FigureSkipped)  # reported below, one line each
        written, skipped = render(args.dir, args.out, args.figure, args.trial, args.condition,
                                  args.dpi)
    for name, why in skipped.items():
        print(f"spcoa plot: skipped {name}: {why}", file=sys.stderr)
    if args.json:
        print(json.dumps({"figures": {k: str(v) for k, v in written.items()}, "skipped": skipped},
                         ensure_ascii=False))
    else:
        for path in written.values():
            print(path)
    return 0
