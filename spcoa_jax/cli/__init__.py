"""The ``spcoa`` command: a thin dispatcher over the command modules of each part.

Each command module exposes ``add_arguments(parser)`` and ``main(args) -> int``; it is imported
only when its command runs, so ``spcoa --help`` stays fast and one part's import cost never
lands on another's command.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from spcoa_jax.errors import SpcoaError

COMMANDS = {
    "localize": ("spcoa_jax.cli.localize", "Monte Carlo localization and fixed-lag smoothing"),
    "calibrate": ("spcoa_jax.localize.calibrate", "fit sensor and motion parameters to a stream"),
    "segment": ("spcoa_jax.cli.segment", "unsupervised word discovery and PAR"),
    "learn": ("spcoa_jax.cli.learn", "learn spatial concepts (blocked Gibbs)"),
    "run": ("spcoa_jax.cli.run", "config-driven multi-trial sweeps"),
    "plot": ("spcoa_jax.plots", "the paper's figures from a result folder"),
    "bench": ("spcoa_jax.cli.bench", "benchmarks that print one JSON line"),
}


def build_parser(available_only: bool = True) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="spcoa", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (module_name, help_text) in COMMANDS.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as err:
            if available_only and _is_missing_part(err, module_name):
                continue  # a part not built yet
            raise
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(p)
        p.set_defaults(_main=module.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args._main(args) or 0)
    except SpcoaError as err:
        print(f"spcoa {args.command}: error: {err}", file=sys.stderr)
        return 2


def _is_missing_part(err: ModuleNotFoundError, module_name: str) -> bool:
    """True when the command's own module (or its package) is absent, not one of its imports."""
    return module_name == err.name or module_name.startswith(f"{err.name}.")


if __name__ == "__main__":
    sys.exit(main())
