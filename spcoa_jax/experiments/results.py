"""The result store of a sweep: atomic files, the append-only ``results.jsonl`` (whose torn last
line a resume drops), the summaries, and the progress bar on stderr."""

from __future__ import annotations

import io
import json
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.experiments.config import Config

METRICS = ("ARI_C", "ARI_i", "PAR_sentence", "PAR_name", "loc_error_m", "EAR")
BASELINE = "mcl_baseline"
"""The plain-MCL condition of results.jsonl and localization.npz."""
RESULTS = "results.jsonl"
POSITIONS = "positions.json"
"""A dataset run's unit of positions and their extent in metres."""


def conditions(config: Config) -> list[str]:
    """Every condition of the config, in result order."""
    return [f"{m}/{model}" for m in config.speech.methods for model in config.gibbs.models] + [BASELINE]


def write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def save_npz(path: Path, **arrays) -> None:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, buf.getvalue())


def append_line(path: Path, record: dict) -> None:
    """Append one JSON line with a single write (a kill leaves it whole or torn, never mixed)."""
    data = (json.dumps(record, ensure_ascii=False) + "\n").encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)


def read_results(path: Path) -> list[dict]:
    """The complete lines of ``results.jsonl``. A line is written whole with its newline, so
    bytes after the last newline are a line torn by a kill: they are cut off the file, and the
    next append starts clean. A malformed complete line is an error."""
    if not path.exists():
        return []
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    records = []
    for number, line in enumerate(data[:end].split(b"\n")[:-1], 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            record = None
        if not (isinstance(record, dict) and {"trial", "condition"} <= record.keys()):
            raise SpcoaError("expected one JSON object with 'trial' and 'condition' per line",
                             path=path, line=number)
        records.append(record)
    if end != len(data):
        write_atomic(path, data[:end])
    return records


# --- summaries ---------------------------------------------------------------------------

def mean_std(values) -> dict:
    """{mean, std, n} of a metric's values (float64)."""
    v = np.asarray(values, np.float64)
    return {"mean": float(v.mean()), "std": float(v.std()), "n": int(v.size)}


def summarize(records: list[dict], order: list[str]) -> dict:
    """condition → metric → {mean, std, n} over the trials' lines."""
    out = {}
    for condition in order:
        rows = [r for r in records if r["condition"] == condition]
        stats = {m: mean_std([r[m] for r in rows if m in r]) for m in METRICS
                 if any(m in r for r in rows)}
        if stats:
            out[condition] = stats
    return out


def summary_markdown(summary: dict, title: str) -> str:
    header = "| condition | " + " | ".join(METRICS) + " |\n"
    rule = "| --- |" + " --- |" * len(METRICS) + "\n"
    rows = []
    for condition, stats in summary.items():
        cells = [f"{stats[m]['mean']:.3f} ± {stats[m]['std']:.3f} (n={stats[m]['n']})"
                 if m in stats else "—" for m in METRICS]
        rows.append(f"| {condition} | " + " | ".join(cells) + " |\n")
    return f"# {title}\n\n" + header + rule + "".join(rows)


# --- progress ----------------------------------------------------------------------------

class Progress:
    """A plain-text progress bar on stderr: done/total (trial, condition) pairs, elapsed, ETA.
    Thread-safe (the runner's learning threads advance it)."""

    def __init__(self, total: int, done: int, stream=sys.stderr, width: int = 30):
        self.total, self.done, self.stream, self.width = total, done, stream, width
        self.start, self.start_done = time.perf_counter(), done
        self.lock = threading.Lock()

    def advance(self, n: int, what: str) -> None:
        with self.lock:
            self._advance(n, what)

    def _advance(self, n: int, what: str) -> None:
        self.done = min(self.total, self.done + n)
        elapsed = time.perf_counter() - self.start
        rate = (self.done - self.start_done) / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        filled = self.width * self.done // max(self.total, 1)
        self.stream.write(f"\r[{'#' * filled}{'-' * (self.width - filled)}] {self.done}/"
                          f"{self.total} {elapsed:6.0f}s elapsed, ETA {eta:5.0f}s  {what:<24}")
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()
