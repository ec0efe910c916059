from spcoa_jax.speech.segment import Segmentation, segment  # noqa: F401
