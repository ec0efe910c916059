"""Paired comparisons of conditions over the same trials: the claims a sweep makes (SpCoA ahead
of the DPM, one segmentation ahead of another, concept-aided MCL ahead of plain MCL) decided by
the trial-by-trial differences, not by two means whose spreads overlap.

Every trial runs every condition on the same world, stream and keys, so the difference of a
metric between two conditions within a trial removes what the trials share. Per comparison:
the mean paired difference with a percentile bootstrap 95 % interval (trials resampled with
replacement, a fixed generator so that a summary is reproducible), the number of trials where
the first condition is ahead, and the two-sided Wilcoxon signed-rank p-value.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.stats import wilcoxon

PAIRED = "paired"
"""summary.json's key of the comparisons (a list; every other key is a condition)."""
LOWER_IS_BETTER = frozenset({"loc_error_m"})
BOOTSTRAP = 10_000
"""Bootstrap resamples per comparison."""


def comparisons(order: list[str], baseline: str, words_only: str = "dpm") -> list[tuple]:
    """(a, b, metrics) for the conditions of ``order`` ("method/model" and the ``baseline``):
    each model with positions against the words-only model (ARI_C), each pair of methods under
    one model (ARI_C and the PARs), the engine's SpCoA against the paper's as printed, and each
    model with positions against the baseline (the localization metrics)."""
    pairs = [tuple(c.split("/")) for c in order if c != baseline]
    methods = list(dict.fromkeys(m for m, _ in pairs))
    models = list(dict.fromkeys(model for _, model in pairs))
    out = []
    for model in models:
        if model != words_only and words_only in models:
            out += [(f"{m}/{model}", f"{m}/{words_only}", ("ARI_C",)) for m in methods]
    for model in models:
        out += [(f"{m1}/{model}", f"{m2}/{model}", ("ARI_C", "PAR_sentence", "PAR_name"))
                for m1, m2 in itertools.combinations(methods, 2)]
    if "spcoa" in models and "spcoa_paper" in models:  # the engine against the paper as printed
        out += [(f"{m}/spcoa", f"{m}/spcoa_paper", ("ARI_C", "PAR_name", "loc_error_m", "EAR"))
                for m in methods]
    for model in models:
        if model != words_only and baseline in order:
            out += [(f"{m}/{model}", baseline, ("loc_error_m", "EAR")) for m in methods]
    return [(a, b, metrics) for a, b, metrics in out if a in order and b in order]


def bootstrap_interval(d, resamples: int = BOOTSTRAP, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap 95 % interval of the mean of the paired differences ``d``."""
    d = np.asarray(d, np.float64)
    pick = np.random.default_rng(seed).integers(0, d.size, size=(resamples, d.size))
    lo, hi = np.percentile(d[pick].mean(axis=1), [2.5, 97.5])
    return float(lo), float(hi)


def paired_difference(a, b, lower_is_better: bool = False) -> dict:
    """a − b over the trials both hold ({trial: value} each): mean, bootstrap 95 % interval,
    trials where a is ahead (lower where ``lower_is_better``), n, Wilcoxon p (1 where every
    difference is 0; absent with fewer than two trials)."""
    trials = sorted(set(a) & set(b))
    d = np.array([a[t] - b[t] for t in trials], np.float64)
    out = {"n": len(trials)}
    if not trials:
        return out
    ahead = d < 0 if lower_is_better else d > 0
    out.update(mean=float(d.mean()), ci95=list(bootstrap_interval(d)), ahead=int(ahead.sum()))
    if len(trials) >= 2:
        out["wilcoxon_p"] = 1.0 if np.all(d == 0) else float(wilcoxon(d).pvalue)
    return out


def paired_table(records: list[dict], order: list[str], baseline: str) -> list[dict]:
    """Every comparison of :func:`comparisons` on every metric both conditions have, from the
    result lines (one per trial and condition)."""
    value = {}
    for r in records:
        for metric, v in r.items():
            value.setdefault((r["condition"], metric), {})[r["trial"]] = v
    rows = []
    for a, b, metrics in comparisons(order, baseline):
        for m in metrics:
            if (a, m) in value and (b, m) in value:
                rows.append({"a": a, "b": b, "metric": m,
                             **paired_difference(value[a, m], value[b, m],
                                                 m in LOWER_IS_BETTER)})
    return rows


def paired_markdown(rows: list[dict]) -> str:
    """The comparisons as a table: difference, interval, trials ahead, p."""
    lines = ["| a − b | metric | mean difference | 95 % interval | a ahead | Wilcoxon p |\n",
             "| --- | --- | --- | --- | --- | --- |\n"]
    for r in rows:
        if "mean" not in r:
            continue
        p = f"{r['wilcoxon_p']:.3g}" if "wilcoxon_p" in r else "—"
        lo, hi = r["ci95"]
        lines.append(f"| {r['a']} − {r['b']} | {r['metric']} | {r['mean']:+.3f} | "
                     f"[{lo:+.3f}, {hi:+.3f}] | {r['ahead']} of {r['n']} | {p} |\n")
    return "".join(lines)
