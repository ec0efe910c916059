"""The stress protocol: the development teachings (CC4F, SIGVerseV2, the built-in worlds) moved
toward what real buildings are like, and every model scored on each point of that grid.

Real buildings differ from the development ones where a model is weakest: a place's utterances
spread along a corridor (``sigma=S``: every teaching position moved by N(0, S² I) per axis,
redrawn until it lands on free space of the map), a place taught at two spots
(``two_spots=D``: every other utterance of each place moved D metres in a random direction,
onto free space), few utterances per place (``per_place=N``: N kept at random per place).
Defaults are chosen where they hold on the whole grid (docs/log.md), not on one point of it.

A point's draws depend on (seed, point) alone; each (dataset, point, model, seed) is one line
of ``results.jsonl`` (``trial``: the seed, ``condition``: the model), so an interrupted run
resumes where it stopped.
"""

from __future__ import annotations

import json
import zlib
from pathlib import Path
from typing import Callable

import numpy as np

from spcoa_jax.atomic import write_atomic
from spcoa_jax.concepts.hyper import Hyper
from spcoa_jax.data import data_root
from spcoa_jax.errors import SpcoaError
from spcoa_jax.experiments.baselines import kmeans_seed
from spcoa_jax.experiments.config import Stress
from spcoa_jax.experiments.learning import learn_seeds, model_spec
from spcoa_jax.experiments.paired import paired_difference
from spcoa_jax.experiments.results import append_line, mean_std, read_results
from spcoa_jax.experiments.teaching import Teaching, _with_spots, dataset_teaching, world_teaching
from spcoa_jax.robot.grid import free_mask
from spcoa_jax.world.scenario import make_trial
from spcoa_jax.world.spcodataset import load_teaching

WORLDS = ("room", "floor")
REDRAWS = 100
"""Rounds of redrawing a moved position that left the free space (then it stays where it was)."""


def parse_point(point: str) -> tuple[str, float]:
    """``"sigma=2"`` → ("sigma", 2.0); the kinds are sigma, two_spots and per_place."""
    kind, _, value = point.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = -1.0
    if kind not in ("sigma", "two_spots", "per_place") or number < 0 or (
            kind == "per_place" and (number < 1 or number != int(number))):
        raise SpcoaError(f"unknown stress point {point!r}; expected sigma=S (m), two_spots=D (m) "
                         "or per_place=N (N >= 1)", key="stress.points")
    return kind, number


def _on_free_space(rng, x, step: Callable, free) -> np.ndarray:
    """x moved by ``step(rng, n)`` [n, 2], each moved point redrawn while ``free`` rejects it."""
    moved = np.array(x, np.float64)
    todo = np.ones(len(x), bool)
    for _ in range(REDRAWS):
        candidate = x[todo] + step(rng, int(todo.sum()))
        ok = free(candidate)
        index = np.flatnonzero(todo)
        moved[index[ok]] = candidate[ok]
        todo[index[ok]] = False
        if not todo.any():
            break
    return moved.astype(np.float32)


def free_test(grid) -> Callable:
    """points [n, 2] → [n] whether each lies in a free cell of ``grid`` (no grid: always)."""
    if grid is None:
        return lambda p: np.ones(len(p), bool)
    mask = np.asarray(free_mask(grid))
    origin, resolution = np.asarray(grid.origin), float(grid.resolution)

    def free(p):  # world_to_cell's arithmetic in numpy: called once per redraw round
        rc = np.floor((np.asarray(p)[:, ::-1] - origin[1::-1]) / resolution).astype(np.int64)
        inside = (rc >= 0).all(1) & (rc[:, 0] < mask.shape[0]) & (rc[:, 1] < mask.shape[1])
        rc = np.where(inside[:, None], rc, 0)
        return inside & mask[rc[:, 0], rc[:, 1]]

    return free


def stressed(teaching: Teaching, grid, point: str, seed: int) -> Teaching:
    """``teaching`` at one stress point, its draws seeded by (seed, point)."""
    kind, value = parse_point(point)
    rng = np.random.default_rng([seed, zlib.crc32(point.encode())])
    free = free_test(grid)
    if kind == "sigma":
        x = teaching.x if value == 0 else _on_free_space(
            rng, teaching.x, lambda r, n: value * r.standard_normal((n, 2)), free)
        return _with_spots(teaching._replace(x=x))
    places = np.asarray(teaching.places)
    if kind == "two_spots":
        second = np.zeros(len(places), bool)
        for p in np.unique(places):
            second[np.flatnonzero(places == p)[1::2]] = True

        def away(r, n):
            angle = r.uniform(0, 2 * np.pi, n)
            return value * np.stack([np.cos(angle), np.sin(angle)], 1)

        x = np.array(teaching.x)
        x[second] = _on_free_space(rng, teaching.x[second], away, free)
        return _with_spots(teaching._replace(x=x))
    keep = np.sort(np.concatenate([rng.permutation(np.flatnonzero(places == p))[:int(value)]
                                   for p in np.unique(places)]))
    return _with_spots(teaching._replace(
        x=teaching.x[keep], sentences=tuple(teaching.sentences[k] for k in keep),
        labels=teaching.labels[keep], places=places[keep]))


def base_teaching(name: str):
    """seed → (the unstressed teaching, its map) of a dataset folder or a built-in world (a
    world's trial generated once for both)."""
    if name in WORLDS:
        def trial_of(seed):
            trial = make_trial(name, seed)
            return world_teaching(trial), trial.grid

        return trial_of
    folder = Path(name) if Path(name).is_dir() else data_root() / "SpCoDataset" / name
    if not folder.is_dir():
        raise SpcoaError(f"stress dataset {name!r}: no folder {folder} (a SpCoDataset folder "
                         f"name, a path, or one of {WORLDS})", key="stress.datasets")
    data = load_teaching(folder)
    teaching = dataset_teaching(data)
    return lambda seed: (teaching, data.grid)


def _spec(model: str, hyper: Hyper):
    if model == "switch":  # the default before 2026-12-25, as it was
        return model_spec("spcoa", hyper, words="switch", switch_start="coin")
    if model == "templates":
        return model_spec("spcoa", hyper, words="templates")
    return model_spec(model, hyper)


def score_one(teaching: Teaching, model: str, seed: int, chains: int, iterations: int) -> float:
    """ARI_C of one model on one stressed teaching (one seed)."""
    if model == "kmeans":
        return kmeans_seed(seed, teaching.x, teaching.labels).ari_true
    scores, _ = learn_seeds(lambda s: teaching, 1, _spec(model, Hyper()), seed_offset=seed,
                            chains=chains, iterations=iterations)
    return float(scores["ARI_C"][0])


def run_stress(stress: Stress, out: Path, chains: int, iterations: int,
               progress: Callable[[str], None] = lambda line: None) -> dict:
    """Every (dataset, point, model, seed) not yet in ``out/results.jsonl``, then the summary:
    per dataset and point, each model's ARI_C over the seeds."""
    for p in stress.points:
        parse_point(p)
    out.mkdir(parents=True, exist_ok=True)
    results = out / "results.jsonl"
    records = read_results(results) if results.exists() else []
    done = {(r["dataset"], r["point"], r["condition"], r["trial"]) for r in records}
    seeds = range(stress.first_seed, stress.first_seed + stress.seeds)
    for name in stress.datasets:
        teaching_of = base_teaching(name)
        for point in stress.points:
            for seed in seeds:
                teaching = None
                for model in stress.models:
                    if (name, point, model, seed) in done:
                        continue
                    teaching = teaching or stressed(*teaching_of(seed), point, seed)
                    record = {"trial": seed, "condition": model, "dataset": name, "point": point,
                              "ARI_C": score_one(teaching, model, seed, chains, iterations)}
                    append_line(results, record)
                    records.append(record)
                    progress(json.dumps(record))
    summary = summarize_stress([r for r in records if r["trial"] in seeds], stress)
    write_atomic(out / "summary.json", json.dumps(summary, indent=1).encode())
    write_atomic(out / "summary.md", stress_markdown(summary, stress).encode())
    return summary


DEFAULT = "templates"
"""The model the others are compared with, paired over the seeds."""


def summarize_stress(records: list[dict], stress: Stress) -> dict:
    """{dataset: {point: {model: {mean, std, n}, "paired": {"templates - m": ...}}}} of ARI_C,
    the paired differences (:func:`~spcoa_jax.experiments.paired.paired_difference`) over the
    seeds that both models ran."""
    table: dict = {}
    for r in records:
        table.setdefault(r["dataset"], {}).setdefault(r["point"], {}).setdefault(
            r["condition"], {})[r["trial"]] = r["ARI_C"]
    out: dict = {}
    for d, points in table.items():
        for p, cell in points.items():
            row = {m: mean_std(list(v.values())) for m, v in cell.items()}
            if DEFAULT in cell:
                row["paired"] = {f"{DEFAULT} - {m}": paired_difference(cell[DEFAULT], v)
                                 for m, v in cell.items() if m != DEFAULT}
            out.setdefault(d, {})[p] = row
    return out


def stress_markdown(summary: dict, stress: Stress) -> str:
    """One row per (dataset, point), one column per model: mean ARI_C over the seeds (and n);
    then the default's paired lead over each other model: mean [95 % interval], seeds ahead."""
    models = list(stress.models)
    head = "| data | point | " + " | ".join(models) + " |\n"
    rule = "| --- | --- |" + " --- |" * len(models) + "\n"
    others = [m for m in models if m != DEFAULT]
    head2 = "| data | point | " + " | ".join(f"{DEFAULT} − {m}" for m in others) + " |\n"
    rule2 = "| --- | --- |" + " --- |" * len(others) + "\n"
    rows, rows2 = [], []
    for d, points in summary.items():
        for p, cell in points.items():
            rows.append(f"| {d} | {p} | " + " | ".join(
                f"{cell[m]['mean']:.3f} (n={cell[m]['n']})" if m in cell else "—"
                for m in models) + " |")
            paired = cell.get("paired", {})
            rows2.append(f"| {d} | {p} | " + " | ".join(
                _lead(paired.get(f"{DEFAULT} - {m}")) for m in others) + " |")
    return (head + rule + "\n".join(rows) + "\n\n" + head2 + rule2 + "\n".join(rows2) + "\n")


def _lead(diff: dict | None) -> str:
    if not diff or "mean" not in diff:
        return "—"
    lo, hi = diff["ci95"]
    return f"{diff['mean']:+.3f} [{lo:+.3f}, {hi:+.3f}], {diff['ahead']}/{diff['n']}"
