"""The real laser logs' table (docs/results.md): maps and MCL on each CARMEN log of
``$SPCOA_DATA/carmen``, one ``spcoa`` command per cell, with the shipped defaults.

    python experiments/laser_logs.py [--seeds 5] [--work DIR] > laser_logs.md

Three ways to get a map and the scans localized on it: the whole log on its own map ("full";
the scans being localized built the map), the odd scans on a map of the even ones ("odd on
even"), and the second half on a map of the first ("2nd on 1st"). Each is run tracking from
the first reference pose and globally from uniform particles; the calibrated field and α
(``spcoa calibrate --log`` on the even scans) and the beam model (one seed: it ray-casts every
beam) against the defaults on the odd scans. ``seconds`` and the real-time factor are the
compiled filter's, one process at a time: run it on an idle machine.
"""

from __future__ import annotations

import argparse
import gzip
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from spcoa_jax.data import data_root

LOGS = ("intel", "aces", "csail")
SPLITS = {"full": (None, None), "odd on even": ("::2", "1::2"), "2nd on 1st": (":{h}", "{h}:")}


def spcoa(*args: str) -> dict:
    out = subprocess.run([sys.executable, "-m", "spcoa_jax", *args], check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def scans_of(path: Path) -> int:
    with gzip.open(path, "rt") as f:
        return sum(line.startswith("FLASER") for line in f)


def cell(result: dict, global_start: bool) -> str:
    text = f"{result['mean_error_m']:.3f} m, EAR {result['EAR']:.3f}"
    if global_start:
        steps = result["per_seed"]["converged_step"]
        done = [s for s in steps if s is not None]
        after = [e for e in result["per_seed"]["EAR_after_convergence"] if e is not None]
        text += (f"; converged {len(done)}/{len(steps)}, by scan {max(done) if done else '—'}"
                 f" of {result['steps']}, EAR after {min(after) if after else float('nan'):.3f}")
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--work", help="folder for the maps (default: a temporary one)")
    args = parser.parse_args()
    work = Path(args.work or tempfile.mkdtemp(prefix="laser_logs_"))
    seeds = ["--seeds", str(args.seeds)]
    print("| log | map | scans localized | tracking | global | real-time factor (tracking) |")
    print("| --- | --- | --- | --- | --- | --- |")
    calibration_rows = []
    for name in LOGS:
        log = data_root() / "carmen" / f"{name}-corrected.log.gz"
        half = scans_of(log) // 2
        for split, (mapped, localized) in SPLITS.items():
            mapped = mapped and mapped.format(h=half)
            localized = localized and localized.format(h=half)
            folder = work / name / split.replace(" ", "_")
            spcoa("map", "--log", str(log), "--out", str(folder),
                  *(["--scan-range", mapped] if mapped else []))
            run = ["localize", "--log", str(log), "--map", str(folder / "map.yaml"),
                   *(["--scan-range", localized] if localized else [])]
            track, glob = spcoa(*run, *seeds), spcoa(*run, *seeds, "--global")
            rtf = track["real_time_factor"]
            print(f"| {name} | {split} | {track['steps']} | {cell(track, False)} | "
                  f"{cell(glob, True)} | {f'{rtf:,.0f}×' if rtf else 'no clock'} |", flush=True)
            if split == "odd on even":
                fitted = spcoa("calibrate", "--log", str(log), "--map",
                               str(folder / "map.yaml"), "--scan-range", mapped)
                calibration = folder / "calibration.json"
                calibration.write_text(json.dumps(fitted))
                tuned = spcoa(*run, *seeds, "--calibration", str(calibration))
                beam = spcoa(*run, "--sensor", "beam")
                calibration_rows.append((name, track, tuned, fitted, beam))
    print("\n| log | odd on even, defaults | with `spcoa calibrate --log` (even scans) | fitted "
          "| beam model (seed 0) |")
    print("| --- | --- | --- | --- | --- |")
    for name, track, tuned, fitted, beam in calibration_rows:
        alpha = ", ".join(f"{fitted[f'alpha{i}']:.3g}" for i in range(1, 5))
        print(f"| {name} | {cell(track, False)} | {cell(tuned, False)} | σ_hit "
              f"{fitted['sigma_hit']:.3f}, z_hit {fitted['z_hit']:.2f}, α {alpha} | "
              f"{cell(beam, False)}, {beam['seconds']:.0f} s |")


if __name__ == "__main__":
    main()
