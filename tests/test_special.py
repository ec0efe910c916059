"""kernels.special against scipy."""

import jax
import numpy as np
from scipy.special import gammaln

from kernels.special import lgamma_positive


def test_lgamma_positive_matches_scipy_to_float32_accuracy():
    # across the shift at 8, from below the Dirichlet prior's β0 to large concept counts
    a = np.concatenate([np.geomspace(1e-4, 1e6, 4001), np.linspace(7.5, 8.5, 101)])
    a = a.astype(np.float32)
    got = np.asarray(jax.jit(lgamma_positive)(a), np.float64)
    exact = gammaln(a.astype(np.float64))
    # float32 rounds log Γ(a) itself to 6e-8 relative; the series and the shift add a few ulps
    np.testing.assert_allclose(got, exact, rtol=5e-6, atol=5e-6)
    reference = np.asarray(jax.jit(jax.scipy.special.gammaln)(a), np.float64)
    assert np.max(np.abs(got - exact)) < 2 * np.max(np.abs(reference - exact)) + 1e-6


def test_lgamma_positive_of_zero_is_infinite():
    assert np.isposinf(float(lgamma_positive(np.float32(0.0))))
