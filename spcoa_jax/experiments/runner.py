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
(trial, condition) pairs it holds, and recomputes the rest; trials are computed in fixed
batches of ``experiment.batch``, and each condition's numbers depend only on its own keys, so
the rerun's numbers equal an uninterrupted run's. With ``[sweep]`` every combination of the
swept values is a sub-folder ``key=value,...`` holding such a folder, and ``DIR/sweep.json``
maps each to its summary.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.experiments import hearing, pipeline, scale
from spcoa_jax.experiments.config import Config, to_dict, with_value
from spcoa_jax.experiments.results import (BASELINE, RESULTS, Progress, append_line, conditions,
                                           read_results, save_npz, summarize, summary_markdown,
                                           write_atomic)
from spcoa_jax.metrics import ear

# --- the runner --------------------------------------------------------------------------

_RESUMABLE_KEYS = {"trials", "out", "batch"}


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
    order = conditions(config)
    trials = config.experiment.trials
    todo = [t for t in range(trials) if any((t, c) not in done for c in order)]
    bar = Progress(trials * len(order), sum((t, c) in done for t in range(trials) for c in order),
                   stream=sys.stderr if progress else open(os.devnull, "w"))
    source = pipeline.make_source(config)
    B = config.experiment.batch
    for start in range(0, trials, B):
        batch = [t for t in range(start, min(start + B, trials))]
        if not any(t in todo for t in batch):
            continue
        lines = run_batch(config, source, batch, out if writer else None, bar)
        for record in lines:
            if writer and (record["trial"], record["condition"]) not in done:
                append_line(results, record)
                done.add((record["trial"], record["condition"]))
                records.append(record)
    summary = summarize([r for r in records if r["trial"] < trials], order)
    if writer:
        write_atomic(out / "summary.json", json.dumps(summary, indent=1).encode())
        write_atomic(out / "summary.md",
                     summary_markdown(summary, f"{config.experiment.name}: {trials} trials").encode())
    return summary


def run_batch(config: Config, source, batch: list[int], out: Path | None, bar: Progress) -> list[dict]:
    """The result lines of the trials ``batch``, computed together; artifacts into ``out``."""
    inputs = [source(t) for t in batch]
    positions = pipeline.teaching_positions(config, batch, inputs)
    lines, runs, learned_of = [], [], {}
    for t, inp, x in zip(batch, inputs, positions):
        key = pipeline.trial_key(config, t)
        heard = hearing.hear(config, key, inp, config.speech.methods)
        runs.append(pipeline.Run(t, BASELINE, inp.problem, None, None))
        for method in config.speech.methods:
            for model in config.gibbs.models:
                r = pipeline.learn(config, key, x, inp, heard[method], method, model)
                learned_of[t, method, model] = r
                bar.advance(1, f"trial {t} {method}/{model}")
                if model == "spcoa":
                    seg = heard[method].segmentation
                    runs.append(pipeline.Run(
                        t, f"{method}_spcoa", inp.problem,
                        pipeline.padded_theta(config, r.theta, f"trial {t} {method}/spcoa"),
                        pipeline.test_utterances(config, inp.problem, heard[method].test_words,
                                                 seg.vocab, r.word_weights)))
        if out is not None:
            _save_learning(out, config, t, inp, x, heard, learned_of)
    start = time.perf_counter()
    err, particles = pipeline.localization_batch(config, runs)
    share = (time.perf_counter() - start) / len(runs)
    metrics = {}
    for k, r in enumerate(runs):
        e = err[k][:r.problem.stream.u.shape[0]]
        metrics[r.trial, r.name] = {"loc_error_m": float(e.mean()),
                                    "EAR": float(ear(e))}
    if out is not None:
        _save_localization(out, runs, err, particles)
    for t in batch:
        for method in config.speech.methods:
            for model in config.gibbs.models:
                r = learned_of[t, method, model]
                record = {"trial": t, "condition": f"{method}/{model}", **r.metrics}
                seconds = r.seconds
                if model == "spcoa":
                    record.update(metrics[t, f"{method}_spcoa"])
                    seconds += share
                record["seconds"] = seconds
                lines.append(record)
        lines.append({"trial": t, "condition": BASELINE, **metrics[t, BASELINE]})
    bar.advance(len(batch), f"localized trials {batch[0]}-{batch[-1]}")
    return lines


def _trial_dir(out: Path, t: int) -> Path:
    return out / "artifacts" / f"trial{t:03d}"


def _save_learning(out: Path, config: Config, t: int, inp, x, heard, learned_of) -> None:
    from spcoa_jax.concepts.store import save_theta

    folder = _trial_dir(out, t)
    if not (out / "artifacts" / "map.npz").exists():
        g = inp.problem.grid
        save_npz(out / "artifacts" / "map.npz", occupancy=np.asarray(g.occupancy, np.float32),
                 resolution=np.asarray(g.resolution, np.float32),
                 origin=np.asarray(g.origin, np.float32))
    save_npz(folder / "teaching.npz", x=np.asarray(x, np.float32),
             labels=np.asarray(inp.teaching.labels), places=np.asarray(inp.teaching.places))
    hyper = pipeline.hyper_of(config)
    for method in config.speech.methods:
        for model in config.gibbs.models:
            r = learned_of[t, method, model]
            sub = folder / f"{method}_{model}"
            save_theta(sub, r.theta, heard[method].segmentation.vocab,
                       hyper if model == "spcoa" else hyper._replace(K=1),
                       {"word_weights": r.word_weights.tolist(), "model": model,
                        "words": method})
            save_npz(sub / "assign.npz", C=r.C, i=r.i)


def _save_localization(out: Path, runs, err, particles) -> None:
    by_trial: dict[int, list[int]] = {}
    for k, r in enumerate(runs):
        by_trial.setdefault(r.trial, []).append(k)
    for t, ks in by_trial.items():
        p = runs[ks[0]].problem
        steps = p.stream.u.shape[0]
        save_npz(_trial_dir(out, t) / "localization.npz",
                 **{f"errors_{runs[k].name}": err[k][:steps].astype(np.float32) for k in ks},
                 x_true=np.asarray(p.stream.x_true, np.float32),
                 utter_steps=np.asarray(p.teach_steps, np.int32))
        for k in ks:
            if k in particles:
                before, after, step = particles[k]
                save_npz(_trial_dir(out, t) / f"particles_{runs[k].name}.npz",
                         before=before.x, after=after.x, before_w=before.log_w,
                         after_w=after.log_w,
                         x_true=np.asarray(p.stream.x_true[step], np.float32),
                         step=np.asarray(step, np.int32))
