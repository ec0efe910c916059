"""Special functions for hot loops, cheaper than the general ones where the domain allows."""

from __future__ import annotations

import jax.numpy as jnp

_HALF_LOG_2PI = 0.9189385332046727
_SHIFT = 8


def lgamma_positive(a):
    """log Γ(a) for a > 0 (elementwise, float32 to about 3e-6 relative, as
    ``jax.scipy.special.gammaln``).

    Stirling's series with two correction terms at z = a + 8 where a < 8 (at z >= 8 its error
    is below 3e-8), shifted back by log a (a+1) … (a+7). Two logs and one division against
    the general function's Lanczos sum of eight divisions and its reflection branch, which is
    what makes it worth having: the collapsed concept sampler evaluates 2·L·J of these per
    datum and sweep, one datum at a time.
    """
    small = a < _SHIFT
    z = jnp.where(small, a + _SHIFT, a)
    rising = a
    for m in range(1, _SHIFT):
        rising = rising * (a + m)
    inv = 1.0 / z
    stirling = ((z - 0.5) * jnp.log(z) - z + _HALF_LOG_2PI
                + inv * (1.0 / 12.0 - inv * inv / 360.0))
    return jnp.where(small, stirling - jnp.log(rising), stirling)
