"""Split–merge moves of whole concepts: started from exact draws of the enumerated posterior of
a tiny problem, the moves alone must leave it unchanged (a Metropolis–Hastings step with a wrong
ratio would not), while accepting often enough for that to say something; and chains that make
them in every sweep (``fit(split_merge=…)``, padded vocabulary and all) sample that posterior."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spcoa_jax.concepts.fit import ModelSpec, fit
from spcoa_jax.concepts.gibbs import sparse_words
from spcoa_jax.concepts.hyper import Hyper, log_joint_collapsed
from spcoa_jax.concepts.hyperprior import FIXED
from spcoa_jax.concepts.split_merge import log_concept_joint, split_merge
from spcoa_jax.errors import SpcoaError

from enumeration import assert_chains_match, partition_posterior

TINY = Hyper(L=3, K=2, alpha=1.0, gamma=1.0, beta0=0.5, m0=(0.0, 0.0), kappa0=1.0,
             V0=((0.5, 0.0), (0.0, 0.5)), nu0=3.0)
X = jnp.array([[0.0, 0.1], [0.2, -0.1], [1.2, 1.0], [0.9, 1.3], [1.0, 1.1]])
O = jnp.array([[1.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 1.0, 1.0],
               [0.0, 1.0, 0.0]])
DRAWS, MOVES = 20000, 3


def _posterior():
    """Every labelled (C, i) of the tiny problem and its posterior probability."""
    states = jnp.array(list(itertools.product(range(TINY.L), repeat=X.shape[0])))
    positions = jnp.array(list(itertools.product(range(TINY.K), repeat=X.shape[0])))
    lj = jax.jit(jax.vmap(jax.vmap(lambda C, i: log_joint_collapsed(X, O, C, i, TINY),
                                   (None, 0)), (0, None)))(states, positions)
    return np.asarray(lj, np.float64), states, positions


@pytest.fixture(scope="module")
def moved():
    """Exact posterior draws of (C, i), and C after MOVES split–merge proposals of each."""
    lj, states, positions = _posterior()
    p = np.exp(lj - np.logaddexp.reduce(lj, axis=None)).ravel()
    draw = np.random.default_rng(5).choice(p.size, size=DRAWS, p=p / p.sum())
    C0 = states[draw // positions.shape[0]]
    i = positions[draw % positions.shape[0]]
    words = sparse_words(O, 3)

    def _moves(key, C, i):
        def _one(C, k):
            return split_merge(k, C, i, words.index, words.count, O.shape[1], O.shape[1],
                               TINY)
        return jax.lax.scan(_one, C, jax.random.split(key, MOVES))

    keys = jax.random.split(jax.random.key(3), DRAWS)
    C, accepted = jax.jit(jax.vmap(_moves))(keys, C0, i)
    return C0, C, i, np.asarray(accepted), partition_posterior(lj, states, positions), lj


def test_moves_leave_the_posterior_unchanged(moved):
    C0, C, i, accepted, exact, _ = moved
    assert_chains_match(C0, i, exact)   # the start is a posterior draw
    assert_chains_match(C, i, exact)    # and so is the state after the moves


def test_moves_accept_splits_and_merges(moved):
    C0, C, _, accepted, _, _ = moved
    used = lambda C: (np.asarray(C)[:, :, None] == np.arange(TINY.L)).any(1).sum(1)
    change = used(C) - used(C0)
    # some proposals go through, of both kinds: the test above is not of a move that stays put
    assert accepted.mean() > 0.1
    assert (change > 0).mean() > 0.02 and (change < 0).mean() > 0.02


def test_concept_joint_differs_from_the_collapsed_joint_by_a_function_of_i():
    # the move's target leaves out only the positions' evidence, which C does not touch
    lj, states, positions = _posterior()
    words = sparse_words(O, 3)
    part = jax.vmap(jax.vmap(lambda C, i: log_concept_joint(C, i, words.index, words.count,
                                                            O.shape[1], TINY), (None, 0)),
                    (0, None))(states, positions)
    rest = lj - np.asarray(part, np.float64)
    np.testing.assert_allclose(rest, np.broadcast_to(rest[:1], rest.shape), atol=2e-3)


@pytest.mark.slow
def test_chains_with_split_merge_sample_the_posterior():
    lj, states, positions = _posterior()
    r = fit(jax.random.key(8), X, O, ModelSpec(TINY, "all", "collapsed", FIXED, split_merge=2),
            chains=3000, iterations=20)
    assert_chains_match(r.state.C, r.state.i, partition_posterior(lj, states, positions))


def test_split_merge_needs_the_collapsed_sampler():
    with pytest.raises(SpcoaError, match="collapsed"):
        fit(jax.random.key(0), X, O, ModelSpec(TINY, "all", "blocked", FIXED, split_merge=1),
            chains=2, iterations=1)
    with pytest.raises(SpcoaError, match=">= 0"):
        fit(jax.random.key(0), X, O, ModelSpec(TINY, "all", "collapsed", FIXED, split_merge=-1),
            chains=2, iterations=1)
