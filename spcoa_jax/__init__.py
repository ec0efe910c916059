"""spcoa-jax: SpCoA (Taniguchi, Taniguchi & Inamura, IEEE TCDS 2016) in JAX."""

from spcoa_jax.errors import SpcoaError
from spcoa_jax.world.spcodataset import SpCoData, load_spcodataset

__all__ = ["SpCoData", "SpcoaError", "load_spcodataset"]
__version__ = "0.1.0"
