"""The sweep runner: trials × conditions into a result folder that survives interruption.

Layout of ``DIR`` (every file written atomically: a temporary file renamed, or one ``os.write``
of a whole line on an ``O_APPEND`` descriptor followed by ``fsync``)::

    config.json                      the resolved config (after --set)
    results.jsonl                    one JSON line per (trial, condition), conditions
                                     "<method>/<model>" and "mcl_baseline"
    summary.json, summary.md         mean / std / n of every metric per condition
    artifacts/map.npz                occupancy [H, W], resolution [], origin [3]
    artifacts/trialNNN/teaching.npz  x [N, 2] (positions used), labels [N], places [N]
    artifacts/trialNNN/<method>_<model>/   theta.npz + theta.json (store.save_theta), assign.npz
    artifacts/trialNNN/localization.npz    errors_<run> [T], x_true [T, 3], utter_steps [U]
    artifacts/trialNNN/particles_<method>_spcoa.npz  before/after [M, 3], before_w/after_w [M],
                                     x_true [3], step []

A rerun reads ``results.jsonl`` (a torn last line from a kill is dropped), skips the
(trial, condition) pairs it holds, and recomputes the rest; trials are computed in batches of
``experiment.batch``, and each condition's numbers depend only on its own keys and data (the
batched MCL runs one row at a fixed width, :func:`~spcoa_jax.rows.row_width`), so the rerun's
numbers equal an uninterrupted run's, whatever ``experiment.batch`` or ``experiment.workers``
(the threads that learn trials side by side, :class:`_Learner`) either run had. With ``[sweep]`` every
combination of the swept values is a sub-folder ``key=value,...`` holding such a folder, and
``DIR/sweep.json`` maps each to its summary.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import NamedTuple

import numpy as np

from spcoa_jax.atomic import save_npz_atomic, write_atomic
from spcoa_jax.concepts.store import save_theta
from spcoa_jax.errors import SpcoaError
from spcoa_jax.experiments import hearing, pipeline, scale
from spcoa_jax.experiments.config import Config, to_dict, with_value
from spcoa_jax.experiments.results import (
    BASELINE,
    POSITIONS,
    RESULTS,
    Progress,
    append_line,
    conditions,
    read_results,
    summarize,
    summary_markdown,
)
from spcoa_jax.experiments.stress import run_stress
from spcoa_jax.metrics import ear

# --- the runner --------------------------------------------------------------------------

# keys a resume may change: they do not change a number (``batch`` only bounds memory: the
# MCL rows run at a width of their own, :func:`~spcoa_jax.rows.row_width`)
_RESUMABLE_KEYS = {"trials", "out", "workers", "batch"}


def _check_same_config(out: Path, config: Config) -> None:
    path = out / "config.json"
    if not path.exists():
        return
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as err:
        raise SpcoaError(f"expected the config of the earlier run ({err})", path=path) from err
    new = to_dict(config)
    for d in (old, new):
        d["experiment"] = {k: v for k, v in d.get("experiment", {}).items()
                           if k not in _RESUMABLE_KEYS}
    if old != new:
        changed = sorted(f"{s}.{k}" for s in set(old) | set(new)
                         for k in set(old.get(s, {})) | set(new.get(s, {}))
                         if old.get(s, {}).get(k) != new.get(s, {}).get(k))
        raise SpcoaError(f"the folder holds a run of another config (differs in {changed}); "
                         "use another --out", path=path)


def run_experiment(config: Config, out: str | Path | None = None, progress: bool = True) -> dict:
    """Run (or resume) the config's sweep into ``out`` (default ``experiment.out``); returns the
    summary (for a ``[sweep]``, point name → summary)."""
    out = Path(out or config.experiment.out)
    scale.initialize(config)
    if config.stress.datasets:
        return run_stress(config.stress, out, config.gibbs.chains, config.gibbs.iterations,
                          progress=(lambda line: print(line, file=sys.stderr)) if progress
                          else (lambda line: None))
    if config.sweep:
        return _run_sweep(config, out, progress)
    return _run_one(config, out, progress)


def _run_sweep(config: Config, out: Path, progress: bool) -> dict:
    keys = [k for k, _ in config.sweep]
    results = {}
    for values in itertools.product(*(v for _, v in config.sweep)):
        point = dataclasses.replace(config, sweep=())
        for k, v in zip(keys, values):
            point = with_value(point, k, v)
        name = ",".join(f"{k}={v}" for k, v in zip(keys, values))
        results[name] = _run_one(point, out / name, progress)
    if scale.is_writer():
        write_atomic(out / "sweep.json", json.dumps(results, indent=1).encode())
    return results


def _run_one(config: Config, out: Path, progress: bool) -> dict:
    writer = scale.is_writer()
    if writer:
        out.mkdir(parents=True, exist_ok=True)
        _check_same_config(out, config)
        write_atomic(out / "config.json", json.dumps(to_dict(config), indent=1).encode())
    results = out / RESULTS
    records = read_results(results) if writer else []
    done = {(r["trial"], r["condition"]) for r in records}
    source = pipeline.make_source(config)
    order = conditions(config, source.localizes)
    trials = trial_range(config)
    todo = [t for t in trials if any((t, c) not in done for c in order)]
    stream = sys.stderr if progress else open(os.devnull, "w")
    notes = [] if source.localizes else [NO_STREAM]
    for note in notes:
        print(f"note: {note}", file=stream)
    bar = _progress(config, done, stream, source.localizes)
    if writer and source.positions is not None:
        write_atomic(out / POSITIONS, json.dumps(source.positions, indent=1).encode())
    B = config.experiment.batch
    batches = [b for b in (list(trials[k:k + B]) for k in range(0, len(trials), B))
               if any(t in todo for t in b)]
    with _Learner(config, source.trial, bar) as learner:
        pending = learner.submit(batches[0]) if batches else []
        for k, batch in enumerate(batches):
            learned = [f.result() for f in pending]
            # the next batch learns while this one localizes
            pending = learner.submit(batches[k + 1]) if k + 1 < len(batches) else []
            for record in record_batch(config, learned, out if writer else None, bar):
                if writer and (record["trial"], record["condition"]) not in done:
                    append_line(results, record)
                    done.add((record["trial"], record["condition"]))
                    records.append(record)
    summary = summarize([r for r in records if r["trial"] in trials], order, notes)
    if writer:
        title = f"{config.experiment.name}: {len(trials)} trials" + (
            f" from trial {trials.start}" if trials.start else "")
        write_atomic(out / "summary.json", json.dumps(summary, indent=1).encode())
        write_atomic(out / "summary.md", summary_markdown(summary, title).encode())
    return summary


def trial_range(config: Config) -> range:
    """The trials a run computes and summarizes: ``experiment.first_trial`` on."""
    e = config.experiment
    return range(e.first_trial, e.first_trial + e.trials)


NO_STREAM = ("localization skipped: the dataset has no sensor stream (stream_data/ and a map), "
             "so no condition has loc_error_m or EAR and there is no mcl_baseline")


def _progress(config: Config, done: set, stream, localizes: bool = True) -> Progress:
    """The bar's work, three kinds of their own cost: a fit per (trial, method, model), per
    trial the smoother's run (its teaching positions) and the test runs (plain MCL, each model
    with positions; global, concept-aided and compiled anew, they cost several smoother runs:
    the room's 16 took 153 s after 4 smoother runs of 46 s). A trial's lines are written
    together, so a trial with its baseline line in is done (without ``localizes``: its last
    condition's line)."""
    trials, methods, models = trial_range(config), config.speech.methods, config.gibbs.models
    runs = 1 + len(methods) * sum(pipeline.spec_of(config, m).positions for m in models)
    fits = sum((t, f"{m}/{model}") in done for t in trials for m in methods
               for model in models)
    last = conditions(config, localizes)[-1]
    localized = sum((t, last) in done for t in trials)
    totals = {"fits": len(trials) * len(methods) * len(models)}
    finished = {"fits": fits}
    if localizes:
        totals["test runs"], finished["test runs"] = len(trials) * runs, localized * runs
    if pipeline.smooths_teaching(config):
        totals["smoothing"], finished["smoothing"] = len(trials), localized
    return Progress(totals, finished, stream=stream)


class TrialLearned(NamedTuple):
    """One trial after learning: its input, teaching positions, speech and every condition's
    Gibbs result, and the test runs it asks of MCL (plain first)."""

    trial: int
    input: pipeline.TrialInput
    x: np.ndarray
    heard: dict                      # method → hearing.Heard
    learned: dict                    # (method, model) → pipeline.Learned
    runs: list                       # pipeline.Run


class _Stopped(Exception):
    """A learning thread ends early: the sweep was interrupted."""


class _Learner:
    """Learns trials on ``experiment.workers`` threads (in order on the caller's thread with
    1, and always so with several processes, whose sharded programs must start in the same
    order on every host).

    A trial is segmentation on the host followed by Gibbs programs in XLA, which releases the
    GIL, and XLA:CPU runs one such program on about one core; so two trials learn side by side
    at nearly twice the rate, and the caller localizes a batch while the next one learns. The
    numbers do not change: every condition draws from its own keys, and concurrent calls of a
    jitted function compile it once."""

    def __init__(self, config: Config, source, bar: Progress):
        self.config, self.source, self.bar = config, source, bar
        workers = 1 if scale.several_processes() else config.experiment.workers
        self.pool = ThreadPoolExecutor(workers) if workers > 1 else None
        self.stop = threading.Event()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop.set()
        if self.pool is not None:
            self.pool.shutdown(wait=exc[0] is None, cancel_futures=True)

    def submit(self, batch: list[int]) -> list:
        """Futures of the batch's trials (their teaching positions computed here, together)."""
        inputs = [self.source(t) for t in batch]
        start = time.perf_counter()
        positions = pipeline.teaching_positions(self.config, batch, inputs)
        if pipeline.smooths_teaching(self.config):
            self.bar.advance("smoothing", len(batch), f"smoothed trials {batch[0]}-{batch[-1]}",
                             seconds=time.perf_counter() - start)
        jobs = [(t, inp, x) for t, inp, x in zip(batch, inputs, positions)]
        if self.pool is None:
            return [_Deferred(self._learn, *job) for job in jobs]
        return [self.pool.submit(self._learn, *job) for job in jobs]

    def _learn(self, t: int, inp, x) -> TrialLearned:
        config = self.config
        key = pipeline.trial_key(config, t)
        if self.stop.is_set():
            raise _Stopped
        heard = hearing.hear(config, key, inp, config.speech.methods)
        learned = {}
        runs = [pipeline.Run(t, BASELINE, inp.test, None, None)] if inp.localizes else []
        for method in config.speech.methods:
            for model in config.gibbs.models:
                if self.stop.is_set():
                    raise _Stopped
                r = pipeline.learn(config, key, x, inp, heard[method], method, model)
                learned[method, model] = r
                self.bar.advance("fits", 1, f"trial {t} {method}/{model}")
                if inp.localizes and pipeline.spec_of(config, model).positions:
                    seg = heard[method].segmentation
                    runs.append(pipeline.Run(
                        t, f"{method}_{model}", inp.test,
                        pipeline.padded_theta(config, r.theta, f"trial {t} {method}/{model}"),
                        pipeline.test_utterances(config, inp.test, heard[method].test_words,
                                                 seg.vocab, r.word_weights,
                                                 heard[method].test_syllables)))
        return TrialLearned(t, inp, x, heard, learned, runs)


class _Deferred:
    """A future of the one-thread learner: computed on the caller's thread when asked for, so
    a batch is localized and written before the next one learns."""

    def __init__(self, fn, *args):
        self.fn, self.args = fn, args

    def result(self):
        return self.fn(*self.args)


def record_batch(config: Config, trials: list[TrialLearned], out: Path | None,
                 bar: Progress) -> list[dict]:
    """The result lines of a batch of learned trials: their test runs localized together;
    artifacts into ``out``."""
    if out is not None:
        for tl in trials:
            _save_learning(out, config, tl)
    runs = [run for tl in trials for run in tl.runs]
    start = time.perf_counter()
    metrics = {}
    if runs:  # a dataset without a stream is not localized
        err, particles = pipeline.localization_batch(config, runs)
        share = (time.perf_counter() - start) / len(runs)
        for k, r in enumerate(runs):
            e = err[k][:r.problem.stream.u.shape[0]]
            metrics[r.trial, r.name] = {"loc_error_m": float(e.mean()), "EAR": float(ear(e))}
        if out is not None:
            _save_localization(out, runs, err, particles)
    lines = []
    for tl in trials:
        for method in config.speech.methods:
            for model in config.gibbs.models:
                r = tl.learned[method, model]
                record = {"trial": tl.trial, "condition": f"{method}/{model}", **r.metrics}
                seconds = r.seconds
                if (tl.trial, f"{method}_{model}") in metrics:
                    record.update(metrics[tl.trial, f"{method}_{model}"])
                    seconds += share
                record["seconds"] = seconds
                if r.names is not None:
                    record["names"] = {str(k): v for k, v in r.names.items()}
                lines.append(record)
        if (tl.trial, BASELINE) in metrics:
            lines.append({"trial": tl.trial, "condition": BASELINE,
                          **metrics[tl.trial, BASELINE]})
    if runs:
        bar.advance("test runs", len(runs),
                    f"localized trials {trials[0].trial}-{trials[-1].trial}",
                    seconds=time.perf_counter() - start)
    return lines


def _trial_dir(out: Path, t: int) -> Path:
    return out / "artifacts" / f"trial{t:03d}"


def _save_learning(out: Path, config: Config, tl: TrialLearned) -> None:
    t, inp, x, heard = tl.trial, tl.input, tl.x, tl.heard
    folder = _trial_dir(out, t)
    g = inp.grid
    if g is not None and not (out / "artifacts" / "map.npz").exists():
        save_npz_atomic(out / "artifacts" / "map.npz",
                        occupancy=np.asarray(g.occupancy, np.float32),
                        resolution=np.asarray(g.resolution, np.float32),
                        origin=np.asarray(g.origin, np.float32))
    save_npz_atomic(folder / "teaching.npz", x=np.asarray(x, np.float32),
                    labels=np.asarray(inp.teaching.labels), places=np.asarray(inp.teaching.places))
    for method in config.speech.methods:
        for model in config.gibbs.models:
            r = tl.learned[method, model]
            sub = folder / f"{method}_{model}"
            save_theta(sub, r.theta, heard[method].segmentation.vocab,
                       pipeline.spec_of(config, model).hyper,
                       {"word_weights": r.word_weights.tolist(), "model": model,
                        "words": method})
            save_npz_atomic(sub / "assign.npz", C=r.C, i=r.i)


def _save_localization(out: Path, runs, err, particles) -> None:
    by_trial: dict[int, list[int]] = {}
    for k, r in enumerate(runs):
        by_trial.setdefault(r.trial, []).append(k)
    for t, ks in by_trial.items():
        p = runs[ks[0]].problem
        steps = p.stream.u.shape[0]
        save_npz_atomic(_trial_dir(out, t) / "localization.npz",
                        **{f"errors_{runs[k].name}": err[k][:steps].astype(np.float32) for k in ks},
                        x_true=np.asarray(p.stream.x_true, np.float32),
                        utter_steps=np.asarray(p.teach_steps, np.int32))
        for k in ks:
            if k in particles:
                before, after, step = particles[k]
                save_npz_atomic(_trial_dir(out, t) / f"particles_{runs[k].name}.npz",
                                before=before.x, after=after.x, before_w=before.log_w,
                                after_w=after.log_w,
                                x_true=np.asarray(p.stream.x_true[step], np.float32),
                                step=np.asarray(step, np.int32))
