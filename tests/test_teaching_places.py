"""Teaching spots: places whose teaching positions coincide are scored as one place (ARI_i and
the place-name PAR), and places apart are left alone."""

import jax.numpy as jnp
import numpy as np
import pytest

from spcoa_jax.concepts.hyper import Theta
from spcoa_jax.experiments.teaching import (
    Teaching,
    ari_against,
    coincident_places,
    label_names,
    place_name_par,
)
from spcoa_jax.speech.syllables import romaji_to_syllables


def _positions(centres, n=10, spread=0.4, seed=0):
    """n teachings around each centre: their mean is the centre, their standard deviation
    ``spread`` on each axis (σ of :func:`coincident_places`)."""
    z = np.random.default_rng(seed).standard_normal((len(centres), n, 2))
    z = (z - z.mean(1, keepdims=True)) / z.std(1, keepdims=True)
    x = np.concatenate([np.asarray(c) + spread * zc for c, zc in zip(centres, z)])
    return x.astype(np.float32), np.repeat(np.arange(len(centres)), n)


def test_coincident_places_are_one_spot():
    x, places = _positions([(0.0, 0.0), (0.25, 0.0), (4.0, 0.0)])
    np.testing.assert_array_equal(coincident_places(x, places), np.repeat([0, 0, 2], 10))


def test_separated_places_are_left_alone():
    """Places 1.2 m apart with a 0.4 m spread (3σ) stay apart: spots are the places."""
    x, places = _positions([(0.0, 0.0), (1.2, 0.0), (0.0, 1.2)], spread=0.4)
    np.testing.assert_array_equal(coincident_places(x, places), places)


def test_merging_is_transitive_and_numbered_by_the_smallest_place():
    x, places = _positions([(5.0, 0.0), (0.0, 0.0), (0.3, 0.0), (0.6, 0.0)], spread=0.4)
    places = np.array([3, 0, 2, 1])[places]       # the chain 0.0 – 0.3 – 0.6 is places 0, 2, 1
    np.testing.assert_array_equal(coincident_places(x, places), np.where(places == 3, 3, 0))


def _two_named_spots():
    """Places 0 and 1 coincide (named kiqchiN and daidokoro, labels 0 and 1); place 2 (geNkaN)
    is 4 m away. Θ says "daidokoro" around the origin and "geNkaN" at (4, 0)."""
    x, places = _positions([(0.0, 0.0), (0.2, 0.0), (4.0, 0.0)], spread=0.3)
    names = label_names([["kiqchiN"], ["daidokoro"], ["geNkaN"]])
    teaching = Teaching(x, ("",) * len(x), places, places, names, coincident_places(x, places))
    words = ["kiqchiN", "daidokoro", "geNkaN"]
    log_W = jnp.log(jnp.array([[0.01, 0.98, 0.01], [0.01, 0.01, 0.98]]))
    theta = Theta(log_W=log_W, mu=jnp.array([[0.1, 0.0], [4.0, 0.0]]),
                  Sigma=jnp.tile(0.1 * jnp.eye(2), (2, 1, 1)), log_phi=jnp.log(jnp.eye(2) + 1e-9),
                  log_pi=jnp.log(jnp.array([0.5, 0.5])))
    return theta, teaching, [tuple(romaji_to_syllables(w)) for w in words]


def test_name_par_counts_a_merged_spot_once_with_either_name_right():
    theta, teaching, syllables = _two_named_spots()
    assert place_name_par(theta, teaching, syllables) == pytest.approx([1.0, 1.0])
    unmerged = place_name_par(theta, teaching._replace(spots=teaching.places), syllables)
    assert len(unmerged) == 3 and unmerged[0] < 1.0 and unmerged[1:] == pytest.approx([1.0, 1.0])


def test_ari_i_against_merged_places():
    """One Gaussian at a spot taught as two places is the right answer for ARI_i."""
    _, teaching, _ = _two_named_spots()
    i = (teaching.places == 2).astype(np.int32)    # one position distribution per spot
    assert ari_against(i, teaching.spots, 4) == pytest.approx(1.0)
    assert ari_against(i, teaching.places, 4) < 0.7


def test_name_par_leaves_out_a_spot_taught_with_no_name():
    theta, teaching, syllables = _two_named_spots()
    unnamed = teaching._replace(names=teaching.names[:2] + ((),))
    assert place_name_par(theta, unnamed, syllables) == pytest.approx([1.0])
