"""What the concept samplers' exactness tests share: the posterior of the partitions (C, i) of
a tiny problem by enumeration, and a chi-square test of the chains' final states against it."""

import numpy as np
from scipy import stats


def canonical(labels):
    """A partition's labels renamed in order of first appearance (label switching removed)."""
    first = {}
    return tuple(first.setdefault(v, len(first)) for v in labels)


def partition_posterior(log_p, states, positions=None) -> dict:
    """{(C, i) canonical: probability} from log p [len(states), len(positions)] over every
    (C, i): C among ``states``, i among ``positions`` (default: the same list)."""
    log_p = np.asarray(log_p, np.float64)
    p = np.exp(log_p - np.logaddexp.reduce(log_p.ravel()))
    exact = {}
    for a, C in enumerate(np.asarray(states)):
        for b, i in enumerate(np.asarray(states if positions is None else positions)):
            key = (canonical(C), canonical(i))
            exact[key] = exact.get(key, 0.0) + p[a, b]
    return exact


def assert_chains_match(C, i, exact: dict) -> None:
    """The chains' final (C, i) [chains, N] are draws from ``exact`` (chi-square, p > 1e-3)."""
    assert_draws_match(np.asarray(C), np.asarray(i), exact=exact)


def assert_draws_match(*assignments, exact: dict, min_cells: int = 1) -> None:
    """The chains' final assignments (each [chains, N]: C, i, ...) are draws from ``exact``,
    keyed by their canonical tuples (chi-square, p > 1e-3), over at least ``min_cells`` cells
    of expected count 5 or more."""
    chains = assignments[0].shape[0]
    seen = {}
    for draw in zip(*assignments):
        key = tuple(canonical(a) for a in draw)
        seen[key] = seen.get(key, 0) + 1
    keys = sorted(exact, key=exact.get, reverse=True)
    expected = np.array([exact[k] for k in keys]) * chains
    observed = np.array([seen.get(k, 0) for k in keys], float)
    assert observed.sum() == chains and set(seen) <= set(exact)
    big = expected >= 5  # chi-square needs expected counts >= 5; pool the rest into one bin
    assert big.sum() >= min_cells
    obs = np.append(observed[big], observed[~big].sum())
    exp = np.append(expected[big], expected[~big].sum())
    assert stats.chisquare(obs, exp).pvalue > 1e-3
