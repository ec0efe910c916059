"""``spcoa bench NAME --json``: each benchmark prints one JSON line of throughput numbers.

A benchmark module exposes ``add_arguments(parser)`` and ``run(args) -> dict``; timings exclude
compilation (every benchmark runs its jitted function once before the clock starts).
"""

from __future__ import annotations

import argparse
import importlib
import json

import jax

from spcoa_jax.cli import _is_missing_part

BENCHMARKS = {
    "mcl": "spcoa_jax.localize.bench",
    "segment": "spcoa_jax.speech.bench",
    "gibbs": "spcoa_jax.concepts.bench",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="benchmark", required=True)
    for name, module_name in BENCHMARKS.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as err:
            if _is_missing_part(err, module_name):
                continue
            raise
        p = sub.add_parser(name, help=(module.__doc__ or name).splitlines()[0])
        p.add_argument("--json", action="store_true", help="print one JSON line (the default output)")
        module.add_arguments(p)
        p.set_defaults(_bench=module.run)


def device_name() -> str:
    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', d.platform)} x{jax.device_count()}"


def main(args: argparse.Namespace) -> int:
    result = {"benchmark": args.benchmark, **args._bench(args), "device": device_name()}
    print(json.dumps(result))
    return 0
