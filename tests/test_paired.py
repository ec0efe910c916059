"""Paired comparisons of conditions against exact answers: the comparisons a sweep makes, the
bootstrap interval against the exact bootstrap distribution, Wilcoxon's exact p, and the table
built from shuffled result lines."""

import itertools
import random

import numpy as np
import pytest

from spcoa_jax.experiments.paired import (
    PAIRED,
    bootstrap_interval,
    comparisons,
    paired_difference,
    paired_table,
)
from spcoa_jax.experiments.results import BASELINE, summarize, summary_markdown

ORDER = ["lattice/spcoa", "lattice/dpm", "bos/spcoa", "bos/dpm", BASELINE]


def test_comparisons_are_the_sweeps_claims():
    assert comparisons(ORDER, BASELINE) == [
        ("lattice/spcoa", "lattice/dpm", ("ARI_C",)),
        ("bos/spcoa", "bos/dpm", ("ARI_C",)),
        ("lattice/spcoa", "bos/spcoa", ("ARI_C", "PAR_sentence", "PAR_name")),
        ("lattice/dpm", "bos/dpm", ("ARI_C", "PAR_sentence", "PAR_name")),
        ("lattice/spcoa", BASELINE, ("loc_error_m", "EAR")),
        ("bos/spcoa", BASELINE, ("loc_error_m", "EAR"))]
    # the paper's model as printed: against the DPM, and the engine's SpCoA against it
    paper = comparisons(["bos/spcoa", "bos/spcoa_paper", "bos/dpm", BASELINE], BASELINE)
    assert ("bos/spcoa_paper", "bos/dpm", ("ARI_C",)) in paper
    assert ("bos/spcoa", "bos/spcoa_paper", ("ARI_C", "PAR_name", "loc_error_m", "EAR")) in paper
    assert ("bos/spcoa_paper", BASELINE, ("loc_error_m", "EAR")) in paper
    # without the DPM or the baseline, those comparisons are gone
    assert comparisons(["lattice/spcoa", "bos/spcoa"], BASELINE) == [
        ("lattice/spcoa", "bos/spcoa", ("ARI_C", "PAR_sentence", "PAR_name"))]


def test_bootstrap_interval_matches_the_exact_bootstrap_distribution():
    d = np.array([0.3, -0.1, 0.2, 0.5, 0.05])
    # every one of the 5^5 resamples, equally likely: the exact bootstrap distribution
    exact = np.array([d[list(p)].mean() for p in itertools.product(range(5), repeat=5)])
    lo, hi = np.percentile(exact, [2.5, 97.5])
    got = bootstrap_interval(d)
    # 10,000 resamples: each end within a few Monte Carlo standard errors of its quantile
    # (sd of the means ≈ 0.07; a quantile's MC error ≈ 0.2 of that here)
    assert got[0] == pytest.approx(lo, abs=0.02) and got[1] == pytest.approx(hi, abs=0.02)
    # with 3 trials the ends are atoms of probability 1/27 > 2.5 %: exactly min and max
    assert bootstrap_interval([0.1, 0.4, -0.2]) == pytest.approx((-0.2, 0.4))


def test_paired_difference_counts_and_wilcoxon_exact_p():
    a = {0: 1.0, 1: 2.0, 2: 3.5, 3: 4.0, 4: 6.0, 9: 1.0}   # trial 9 has no partner
    b = {0: 0.9, 1: 1.8, 2: 3.2, 3: 3.6, 4: 5.5}
    r = paired_difference(a, b)
    assert r["n"] == 5 and r["ahead"] == 5
    assert r["mean"] == pytest.approx(np.mean([0.1, 0.2, 0.3, 0.4, 0.5]))
    # all five differences positive and distinct: exact two-sided p = 2 / 2^5
    assert r["wilcoxon_p"] == pytest.approx(2 / 32)
    # lower is better: a ahead where its error is smaller
    assert paired_difference(a, b, lower_is_better=True)["ahead"] == 0
    assert paired_difference({0: 1.0, 1: 2.0}, {0: 1.0, 1: 2.0})["wilcoxon_p"] == 1.0
    assert "wilcoxon_p" not in paired_difference({0: 1.0}, {0: 0.5})
    assert paired_difference({0: 1.0}, {1: 0.5}) == {"n": 0}


def test_paired_table_pairs_lines_by_trial_and_lands_in_the_summary():
    rng = np.random.default_rng(0)
    records = []
    for t in range(6):
        base = rng.normal()
        records += [{"trial": t, "condition": "lattice/spcoa", "ARI_C": base + 0.5,
                     "loc_error_m": 0.1 + 0.01 * t},
                    {"trial": t, "condition": "lattice/dpm", "ARI_C": base},
                    {"trial": t, "condition": BASELINE, "loc_error_m": 0.3 + 0.01 * t}]
    random.Random(1).shuffle(records)
    order = ["lattice/spcoa", "lattice/dpm", BASELINE]
    rows = {(r["a"], r["b"], r["metric"]): r for r in paired_table(records, order, BASELINE)}
    assert set(rows) == {("lattice/spcoa", "lattice/dpm", "ARI_C"),
                         ("lattice/spcoa", BASELINE, "loc_error_m")}  # no EAR in the lines
    ari = rows["lattice/spcoa", "lattice/dpm", "ARI_C"]
    # the trials' shared part cancels: every difference is 0.5
    assert ari["mean"] == pytest.approx(0.5) and ari["ci95"] == pytest.approx([0.5, 0.5])
    assert rows["lattice/spcoa", BASELINE, "loc_error_m"]["ahead"] == 6
    summary = summarize(records, order)
    assert set(summary) == set(order) | {PAIRED}
    text = summary_markdown(summary, "t")
    assert "| lattice/spcoa − lattice/dpm | ARI_C | +0.500 | [+0.500, +0.500] | 6 of 6 |" in text
    assert text.count("| paired |") == 0
