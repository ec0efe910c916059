"""The DPM baseline of §IV-C: a weak-limit Dirichlet-process mixture of unigrams over the words
alone. It is SpCoA with a single position distribution (K = 1): then φ_l = 1 and every
position term is the same for all concepts, so eq. 13 reduces to Mult(O_t | W_l) π_l and the
sweep is exactly the DPM's Gibbs sampler, with the same hyper-parameters."""

from __future__ import annotations

import jax.numpy as jnp

from spcoa_jax.concepts.fit import FitResult, ModelSpec, fit


def dpm_spec(spec: ModelSpec = ModelSpec()) -> ModelSpec:
    """The words-only DPM with ``spec``'s word model and priors: one position distribution,
    positions not read (so no hyper-prior on V0). Without positions a concept and a sentence
    template are interchangeable roles, and the template DPM's chains settle on concepts by
    template (ARI_C ≈ 0 on CC4F and SIGVerseV2 at every stress point, docs/log.md 2026-12-25):
    its ``"templates"`` is the switch model's one background; ``"mi"`` (weights from the
    positions) is every word as heard."""
    words = {"mi": "all", "templates": "switch"}.get(spec.words, spec.words)
    return spec._replace(hyper=spec.hyper._replace(K=1), words=words, positions=False,
                         prior=spec.prior._replace(V0=None, beta_bg=None))


def fit_dpm(key, O, spec: ModelSpec = ModelSpec(), **fit_options) -> FitResult:
    """Fit the DPM of unigrams (:func:`dpm_spec` of ``spec``) to bags of words O [N, V];
    ``fit_options`` as in :func:`~spcoa_jax.concepts.fit.fit`. The DPM has the same word model
    as SpCoA, so that SpCoA − DPM measures what the positions add."""
    O = jnp.asarray(O, jnp.float32)
    return fit(key, None, O, dpm_spec(spec), **fit_options)
