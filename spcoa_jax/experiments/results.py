"""The result store of a sweep: atomic files, the append-only ``results.jsonl`` (whose torn last
line a resume drops), the summaries, and the progress bar on stderr."""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np

from spcoa_jax.atomic import write_atomic
from spcoa_jax.errors import SpcoaError
from spcoa_jax.experiments.config import Config
from spcoa_jax.experiments.paired import PAIRED, paired_markdown, paired_table

METRICS = ("ARI_C", "ARI_i", "PAR_sentence", "PAR_name", "loc_error_m", "EAR")
BASELINE = "mcl_baseline"
"""The plain-MCL condition of results.jsonl and localization.npz."""
RESULTS = "results.jsonl"
POSITIONS = "positions.json"
"""A dataset run's unit of positions and their extent in metres."""


def conditions(config: Config, localizes: bool = True) -> list[str]:
    """Every condition of the config, in result order (plain MCL last, where the trials are
    localized)."""
    return ([f"{m}/{model}" for m in config.speech.methods for model in config.gibbs.models]
            + [BASELINE] * localizes)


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


NAMES = "names"
"""The summary's key of the learned names (condition → concept → kana, romaji, p, of the
condition's first trial)."""
NOTES = "notes"
"""The summary's key of what the run left out and why (a list of sentences)."""


def summarize(records: list[dict], order: list[str], notes: list[str] = ()) -> dict:
    """condition → metric → {mean, std, n} over the trials' lines, under ``"paired"`` the
    paired comparisons of the conditions (:mod:`~spcoa_jax.experiments.paired`), and under
    ``"names"`` each condition's concepts → name (kana, romaji, p) in its first trial."""
    out = {}
    for condition in order:
        rows = [r for r in records if r["condition"] == condition]
        stats = {m: mean_std([r[m] for r in rows if m in r]) for m in METRICS
                 if any(m in r for r in rows)}
        if stats:
            out[condition] = stats
    out[PAIRED] = paired_table(records, order, BASELINE)
    first = {c: min((r for r in records if r["condition"] == c and "names" in r),
                    key=lambda r: r["trial"], default=None) for c in order}
    names = {c: r["names"] for c, r in first.items() if r is not None}
    if names:
        out[NAMES] = names
    if notes:
        out[NOTES] = list(notes)
    return out


def summary_markdown(summary: dict, title: str) -> str:
    header = "| condition | " + " | ".join(METRICS) + " |\n"
    rule = "| --- |" + " --- |" * len(METRICS) + "\n"
    rows = []
    for condition, stats in summary.items():
        if condition in (PAIRED, NAMES, NOTES):
            continue
        cells = [f"{stats[m]['mean']:.3f} ± {stats[m]['std']:.3f} (n={stats[m]['n']})"
                 if m in stats else "—" for m in METRICS]
        rows.append(f"| {condition} | " + " | ".join(cells) + " |\n")
    paired = summary.get(PAIRED)
    tail = ("\n## Paired differences over the trials\n\n" + paired_markdown(paired)
            if paired else "")
    notes = "".join(f"\n{note}\n" for note in summary.get(NOTES, ()))
    return f"# {title}\n\n" + header + rule + "".join(rows) + tail + notes


# --- progress ----------------------------------------------------------------------------

class Progress:
    """A plain-text progress bar on stderr over kinds of work (``totals``: units of each, e.g.
    Gibbs fits and localization runs), with elapsed time and an ETA that sums, per kind, its
    units left times its measured seconds per unit: a batch of localization runs after the fits
    counts as the time it takes, not as one more fit. Until a kind with work left has been
    measured, the ETA is a lower bound ("ETA ≥"). A unit's time is the ``seconds`` it is
    advanced with, or else the wall time since the previous advance (the throughput, with
    learning threads). Thread-safe (the runner's learning threads advance it)."""

    def __init__(self, totals: dict[str, int], done: dict[str, int] | None = None,
                 stream=sys.stderr, width: int = 30, clock=time.perf_counter):
        self.totals = dict(totals)
        self.done = {k: min(totals[k], (done or {}).get(k, 0)) for k in totals}
        self.seconds = dict.fromkeys(totals, 0.0)   # time measured per kind, this session
        self.measured = dict.fromkeys(totals, 0)    # units it was measured over
        self.stream, self.width, self.clock = stream, width, clock
        self.start = self.last = clock()
        self.lock = threading.Lock()

    def advance(self, kind: str, n: int, what: str, seconds: float | None = None) -> None:
        with self.lock:
            now = self.clock()
            self.seconds[kind] += now - self.last if seconds is None else seconds
            self.last = now
            self.measured[kind] += n
            self.done[kind] = min(self.totals[kind], self.done[kind] + n)
            self._draw(now, what)

    def eta(self) -> tuple[float, bool]:
        """(seconds left, whether that is only a lower bound: a kind with work left unmeasured)."""
        left, bound = 0.0, False
        for kind, total in self.totals.items():
            rest = total - self.done[kind]
            if rest > 0 and self.measured[kind]:
                left += rest * self.seconds[kind] / self.measured[kind]
            bound |= rest > 0 and not self.measured[kind]
        return left, bound

    def _draw(self, now: float, what: str) -> None:
        elapsed = now - self.start
        left, bound = self.eta()
        total, done = sum(self.totals.values()), sum(self.done.values())
        fraction = done / max(total, 1) if bound else elapsed / max(elapsed + left, 1e-9)
        filled = int(self.width * min(fraction, 1.0))
        counts = ", ".join(f"{k} {self.done[k]}/{t}" for k, t in self.totals.items())
        self.stream.write(f"\r[{'#' * filled}{'-' * (self.width - filled)}] {counts} "
                          f"{elapsed:6.0f}s elapsed, ETA {'≥' if bound else ' '}{left:5.0f}s  "
                          f"{what:<24}")
        if done >= total:
            self.stream.write("\n")
        self.stream.flush()
