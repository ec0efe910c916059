"""spcoa-jax: SpCoA (Taniguchi, Taniguchi & Inamura, IEEE TCDS 2016) in JAX."""

from spcoa_jax.errors import SpcoaError

__all__ = ["SpcoaError"]
__version__ = "0.1.0"
