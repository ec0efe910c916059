"""The README's scaling table: ``spcoa bench`` over problem sizes, one fresh process per point.

    python experiments/scaling.py [--quick] > scaling.md

Each row is one ``spcoa bench NAME --json`` run (compilation excluded by the benchmark itself);
a fresh process per point keeps one size's compiled code and memory from colouring the next.
``--quick`` runs the small end of each sweep only (a smoke test of the script); ``--only
gibbs:N segment:utterances`` runs only the named sweeps.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

# (benchmark, size option, sizes, throughput key, unit) per sweep; the other options keep each
# point to a few seconds of work.
SWEEPS = [
    ("mcl", "--particles", [1_000, 10_000, 100_000, 1_000_000], "beam_evals_per_s",
     "beam evals/s", ["--steps", "20"]),
    ("mcl", "--map-scale", [1, 2, 4, 8], "beam_evals_per_s", "beam evals/s",
     ["--particles", "100000", "--steps", "20"]),
    ("gibbs", "--chains", [1, 10, 100, 1_000, 10_000], "chain_iterations_per_s",
     "chain-iterations/s", ["--iterations", "10"]),
    ("gibbs", "--N", [90, 1_000, 10_000], "chain_iterations_per_s", "chain-iterations/s",
     ["--chains", "100", "--iterations", "10"]),
    ("segment", "--utterances", [90, 1_000, 10_000], "utterance_iterations_per_s",
     "utterance-iterations/s", ["--iterations", "5"]),
]


def bench(name: str, options: list[str]) -> dict:
    cmd = [sys.executable, "-m", "spcoa_jax", "bench", name, *options, "--json"]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only the smallest two sizes")
    parser.add_argument("--only", nargs="+", metavar="BENCH:OPTION", default=None,
                        help="run only these sweeps, e.g. gibbs:N segment:utterances")
    args = parser.parse_args()
    print("| benchmark | size | throughput | seconds | device |")
    print("| --- | --- | --- | --- | --- |")
    for name, option, sizes, key, unit, extra in SWEEPS:
        if args.only is not None and f"{name}:{option[2:]}" not in args.only:
            continue
        for size in sizes[:2] if args.quick else sizes:
            r = bench(name, [option, str(size), *extra])
            print(f"| {name} | {option[2:]} {size:,} | {r[key]:.3g} {unit} | "
                  f"{r.get('seconds', float('nan')):.3g} | {r['device']} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
