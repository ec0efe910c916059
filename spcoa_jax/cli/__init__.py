"""The ``spcoa`` command: a thin dispatcher over one module per command.

Each command module exposes ``add_arguments(parser)`` and ``main(args) -> int``. Only the module
of the command being run is imported (the others get a bare sub-parser with their help line),
so ``spcoa --help`` imports neither jax nor matplotlib, and one command's import cost never
lands on another.

Before a command runs, JAX's persistent compilation cache is turned on
(:mod:`spcoa_jax.cache`); ``spcoa --no-cache COMMAND`` or ``SPCOA_CACHE=off`` leaves it off.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from spcoa_jax.cache import CACHE_ENV, enable_compilation_cache
from spcoa_jax.errors import SpcoaError

COMMANDS = {
    "localize": ("spcoa_jax.cli.localize", "Monte Carlo localization and fixed-lag smoothing"),
    "calibrate": ("spcoa_jax.cli.calibrate", "fit sensor and motion parameters to a stream"),
    "map": ("spcoa_jax.cli.map", "an occupancy grid map from a laser log's known poses"),
    "segment": ("spcoa_jax.cli.segment", "unsupervised word discovery and PAR"),
    "learn": ("spcoa_jax.cli.learn", "learn spatial concepts (Gibbs over many chains)"),
    "run": ("spcoa_jax.cli.run", "config-driven multi-trial sweeps"),
    "navigate": ("spcoa_jax.cli.navigate", "plan a path to a spoken place name (Viterbi, A*)"),
    "plot": ("spcoa_jax.cli.plot", "the paper's figures from a result folder"),
    "bench": ("spcoa_jax.cli.bench", "benchmarks that print one JSON line"),
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of every command; ``command``'s sub-parser gets its full arguments (the
    others only their help line)."""
    parser = argparse.ArgumentParser(prog="spcoa", description=__doc__.splitlines()[0])
    parser.add_argument("--no-cache", action="store_true",
                        help="compile every program afresh: no persistent compilation cache "
                             f"(also: {CACHE_ENV}=off; its folder: ${CACHE_ENV}, default "
                             "~/.cache/spcoa-jax/jax)")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == command:
            module = importlib.import_module(module_name)
            module.add_arguments(p)
            p.set_defaults(_main=module.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    args = build_parser(command).parse_args(argv)
    if not args.no_cache:
        enable_compilation_cache()
    try:
        return int(args._main(args) or 0)
    except SpcoaError as err:
        print(f"spcoa {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
