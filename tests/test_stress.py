"""The stress protocol's perturbations and its summary (experiments/stress.py)."""

import numpy as np
import pytest

from spcoa_jax.errors import SpcoaError
from spcoa_jax.experiments.config import Stress
from spcoa_jax.experiments.stress import (
    free_test,
    parse_point,
    stress_markdown,
    stressed,
    summarize_stress,
)
from spcoa_jax.experiments.teaching import Teaching
from spcoa_jax.robot.grid import make_grid


def _teaching(n_places=4, per_place=5):
    places = np.repeat(np.arange(n_places), per_place)
    x = np.stack([2.0 + 3.0 * places, np.full(places.size, 5.0)], 1).astype(np.float32)
    return Teaching(x, tuple(f"s{t}" for t in range(places.size)), places.copy(), places,
                    ((),) * n_places, places.copy())


def _room():
    """A 20 m × 10 m room at 0.1 m, walled, with a 2 m block in its middle that is occupied."""
    occ = np.zeros((100, 200), np.float32)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = 1.0
    occ[40:60, 90:110] = 1.0
    return make_grid(occ, 0.1)


def test_sigma_moves_every_position_onto_free_space_with_its_spread():
    teaching, grid = _teaching(per_place=200), _room()
    moved = stressed(teaching, grid, "sigma=1", seed=3)
    assert np.all(free_test(grid)(moved.x))
    d = moved.x - teaching.x
    assert np.all(np.abs(d).max(0) > 0)
    # far from walls the move is N(0, 1) per axis: its sd within 5 standard errors of 1
    n = d.size
    assert abs(d.std() - 1.0) < 5 / np.sqrt(2 * n)
    # the same (seed, point) draws the same; another seed draws anew
    np.testing.assert_array_equal(stressed(teaching, grid, "sigma=1", seed=3).x, moved.x)
    assert not np.array_equal(stressed(teaching, grid, "sigma=1", seed=4).x, moved.x)
    np.testing.assert_array_equal(stressed(teaching, grid, "sigma=0", seed=3).x, teaching.x)


def test_two_spots_moves_every_other_utterance_of_a_place_by_the_distance():
    teaching, grid = _teaching(), _room()
    moved = stressed(teaching, grid, "two_spots=4", seed=0)
    step = np.linalg.norm(moved.x - teaching.x, axis=1)
    for p in range(4):
        at = np.flatnonzero(teaching.places == p)
        np.testing.assert_allclose(step[at[1::2]], 4.0, rtol=1e-5)
        np.testing.assert_array_equal(step[at[0::2]], 0.0)
    assert np.all(free_test(grid)(moved.x))


def test_per_place_keeps_that_many_of_each_place_in_order():
    teaching = _teaching()
    kept = stressed(teaching, None, "per_place=2", seed=1)
    assert np.bincount(kept.places).tolist() == [2, 2, 2, 2]
    index = [int(s[1:]) for s in kept.sentences]
    assert index == sorted(index)
    np.testing.assert_array_equal(kept.x, teaching.x[index])
    np.testing.assert_array_equal(kept.labels, teaching.labels[index])


@pytest.mark.parametrize("point", ["sigma", "sigma=-1", "per_place=0", "per_place=1.5",
                                   "moved=2"])
def test_bad_points_name_the_key(point):
    with pytest.raises(SpcoaError, match="stress.points"):
        parse_point(point)


def test_summary_pairs_the_default_with_each_model_over_common_seeds():
    records = [{"trial": s, "condition": m, "dataset": "D", "point": "sigma=1", "ARI_C": v}
               for m, values in {"templates": [0.9, 0.8, 0.7], "kmeans": [0.5, 0.6, 0.75]}.items()
               for s, v in enumerate(values)]
    records.append({"trial": 3, "condition": "kmeans", "dataset": "D", "point": "sigma=1",
                    "ARI_C": 0.1})    # a seed the default has not run: not paired
    summary = summarize_stress(records, Stress())
    cell = summary["D"]["sigma=1"]
    assert cell["templates"]["n"] == 3 and cell["kmeans"]["n"] == 4
    lead = cell["paired"]["templates - kmeans"]
    assert lead["n"] == 3 and lead["ahead"] == 2
    np.testing.assert_allclose(lead["mean"], np.mean([0.4, 0.2, -0.05]))
    table = stress_markdown(summary, Stress(models=("templates", "kmeans")))
    assert "| D | sigma=1 | 0.800 (n=3) | 0.488 (n=4) |" in table and "2/3" in table
