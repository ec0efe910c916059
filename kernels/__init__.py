"""Model-agnostic array primitives in pure JAX: samplers, resampling, grid lookups, edit distance.

Nothing here knows about robots or words; ``spcoa_jax`` builds the model from these pieces.
"""
