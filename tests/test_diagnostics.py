"""Chain diagnostics: split-R̂ against the formula written out, its behaviour on mixed and
stuck chains; co-clustering agreement invariant to concept labels; the selection gap's sign."""

import numpy as np
import pytest

from spcoa_jax.concepts.diagnostics import (
    coclustering,
    coclustering_agreement,
    selection_gap,
    split_rhat,
)
from spcoa_jax.errors import SpcoaError


def _split_rhat_oracle(trace):
    """BDA3's split-R̂ written out half by half (the middle draw of an odd chain dropped)."""
    n = trace.shape[1] // 2
    halves = [c[:n] for c in trace] + [c[len(c) - n:] for c in trace]
    m = len(halves)
    means = [sum(h) / n for h in halves]
    grand = sum(means) / m
    B = n / (m - 1) * sum((mj - grand) ** 2 for mj in means)
    W = sum(sum((x - mj) ** 2 for x in h) / (n - 1) for h, mj in zip(halves, means)) / m
    return np.sqrt(((n - 1) / n * W + B / n) / W)


@pytest.mark.parametrize("shape", [(4, 101), (3, 20), (1, 8)])
def test_split_rhat_matches_the_formula(shape):
    trace = np.random.default_rng(shape[1]).standard_normal(shape).cumsum(1)
    assert split_rhat(trace) == pytest.approx(_split_rhat_oracle(trace), rel=1e-10)


@pytest.mark.parametrize("rank", [False, True])
def test_split_rhat_near_one_for_iid_chains(rank):
    trace = np.random.default_rng(0).standard_normal((8, 500))
    assert abs(split_rhat(trace, rank=rank) - 1.0) < 0.02


@pytest.mark.parametrize("rank", [False, True])
def test_split_rhat_large_for_shifted_chains_and_for_a_trend(rank):
    rng = np.random.default_rng(1)
    shifted = rng.standard_normal((4, 200)) + np.array([0.0, 0.0, 3.0, 3.0])[:, None]
    assert split_rhat(shifted, rank=rank) > 1.5
    trend = rng.standard_normal((4, 200)) + np.linspace(0.0, 3.0, 200)  # halves disagree
    assert split_rhat(trend, rank=rank) > 1.2


def test_rank_normalised_rhat_ignores_monotone_maps():
    trace = np.random.default_rng(2).standard_normal((4, 100)) + np.arange(4)[:, None] * 0.3
    assert split_rhat(np.exp(3 * trace), rank=True) == pytest.approx(split_rhat(trace, rank=True))


def test_split_rhat_of_constant_chains():
    assert split_rhat(np.full((4, 10), 7.0)) == 1.0
    assert split_rhat(np.repeat([[5.0], [5.0], [6.0]], 10, axis=1)) == np.inf


def test_split_rhat_refuses_short_traces():
    with pytest.raises(SpcoaError, match="trace"):
        split_rhat(np.zeros((4, 3)))


def _relabelled(C, seed):
    """Each chain's labels permuted at random: the same partitions."""
    rng = np.random.default_rng(seed)
    return np.stack([rng.permutation(C.max() + 1)[c] for c in C])


def test_coclustering_is_the_mean_of_same_concept_indicators():
    C = np.random.default_rng(3).integers(0, 4, (5, 12))
    expected = np.mean([[[c[t] == c[u] for u in range(12)] for t in range(12)] for c in C], 0)
    np.testing.assert_allclose(coclustering(C), expected)


def test_identical_chains_agree_whatever_their_labels():
    c = np.random.default_rng(4).integers(0, 5, 30)
    C = _relabelled(np.tile(c, (6, 1)), 5)
    assert not (C == C[0]).all()                   # the labels differ, the partitions do not
    np.testing.assert_array_equal(coclustering(C), c[:, None] == c[None, :])
    agreement = coclustering_agreement(C, 2)
    assert agreement.selected == pytest.approx(1.0) and agreement.pairwise == pytest.approx(1.0)
    assert agreement.coclustering == 0.0


def test_agreement_is_label_invariant_and_sees_a_stray_chain():
    rng = np.random.default_rng(6)
    c = rng.integers(0, 4, 40)
    C = np.tile(c, (5, 1))
    C[4] = rng.integers(0, 4, 40)                  # one chain in another mode
    a, b = coclustering_agreement(C, 0), coclustering_agreement(_relabelled(C, 7), 0)
    np.testing.assert_allclose(a, b, atol=1e-6)
    assert a.pairwise < a.selected < 1.0           # 3 of 4 others agree with chain 0
    stray = coclustering_agreement(C, 4)
    assert stray.selected < 0.3 and stray.coclustering > a.coclustering


def test_selection_gap_sign():
    log_joint = np.array([-10.0, -5.0, -7.0])
    assert selection_gap(log_joint, 1) == pytest.approx(2.0)      # the best chain was selected
    assert selection_gap(log_joint, 0) == pytest.approx(-5.0)     # a better chain was passed over
    assert np.isnan(selection_gap(log_joint[:1], 0))
