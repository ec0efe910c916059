"""ARI against a brute-force pair-counting oracle (Hubert & Arabie 1985)."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from kernels import contingency as ct

ari = jax.jit(ct.ari, static_argnums=(2, 3))
adjusted_rand_index = jax.jit(ct.adjusted_rand_index)
contingency = jax.jit(ct.contingency, static_argnums=(2, 3))


def _ari_pairs(a, b):
    """Oracle from the four pair counts, over all N(N-1)/2 pairs."""
    same_a = same_b = both = 0
    pairs = 0
    for s, t in itertools.combinations(range(len(a)), 2):
        pairs += 1
        sa, sb = a[s] == a[t], b[s] == b[t]
        same_a += sa
        same_b += sb
        both += sa and sb
    expected = same_a * same_b / pairs
    maximum = (same_a + same_b) / 2
    return 1.0 if maximum == expected else (both - expected) / (maximum - expected)


@pytest.mark.parametrize("seed", range(6))
def test_ari_matches_pair_counting(seed):
    rng = np.random.default_rng(seed)
    n = rng.integers(2, 40)
    a = rng.integers(0, rng.integers(1, 6), n)
    b = rng.integers(0, rng.integers(1, 6), n)
    assert float(ari(jnp.asarray(a), jnp.asarray(b), 6, 6)) == pytest.approx(_ari_pairs(a, b), abs=1e-5)


def test_known_values():
    a = jnp.array([0, 0, 1, 1, 2, 2])
    assert float(ari(a, a, 3, 3)) == pytest.approx(1.0)
    assert float(ari(a, (a + 1) % 3, 3, 3)) == pytest.approx(1.0)  # relabelling
    assert float(ari(jnp.zeros(5, int), jnp.zeros(5, int), 1, 1)) == 1.0
    assert float(ari(jnp.array([0, 0, 1, 1]), jnp.array([0, 1, 0, 1]), 2, 2)) == pytest.approx(-0.5)


def test_batched_over_chains():
    rng = np.random.default_rng(9)
    truth = rng.integers(0, 4, 30)
    chains = rng.integers(0, 5, (7, 30))
    got = jax.vmap(lambda c: ari(c, jnp.asarray(truth), 5, 4))(jnp.asarray(chains))
    np.testing.assert_allclose(np.asarray(got), [_ari_pairs(c, truth) for c in chains], atol=1e-5)
    assert contingency(jnp.asarray(truth), jnp.asarray(truth), 4, 4).sum() == 30
    assert adjusted_rand_index(jnp.eye(3) * 2) == pytest.approx(1.0)
