"""The DPM baseline of §IV-C: a weak-limit Dirichlet-process mixture of unigrams over the words
alone. It is SpCoA with a single position distribution (K = 1): then φ_l = 1 and every
position term is the same for all concepts, so eq. 13 reduces to Mult(O_t | W_l) π_l and the
sweep is exactly the DPM's Gibbs sampler, with the same hyper-parameters."""

from __future__ import annotations

import jax.numpy as jnp

from spcoa_jax.concepts.fit import FitResult, fit
from spcoa_jax.concepts.hyper import Hyper
from spcoa_jax.concepts.hyperprior import FIXED, HyperPrior


def dpm_hyper(hyper: Hyper) -> Hyper:
    """The same hyper-parameters with the position model reduced to one distribution."""
    return hyper._replace(K=1)


def fit_dpm(key, O, hyper: Hyper = Hyper(), chains: int = 64, iterations: int = 100,
            select: str = "joint", sampler: str = "blocked", words: str = "all",
            prior: HyperPrior = FIXED, trace: bool = False, split_merge: int = 0,
            switch_start: str = "coin") -> FitResult:
    """Fit the DPM of unigrams to bags of words O [N, V]; positions play no part (so neither
    does a hyper-prior on V0). ``words`` and ``prior`` as in :func:`fit`: the DPM can have the
    same word model as SpCoA, so that SpCoA − DPM measures what the positions add."""
    O = jnp.asarray(O, jnp.float32)
    x = jnp.zeros((O.shape[0], 2), jnp.float32)
    return fit(key, x, O, dpm_hyper(hyper), chains=chains, iterations=iterations, select=select,
               sampler=sampler, words=words, prior=prior._replace(V0=None), trace=trace,
               split_merge=split_merge, switch_start=switch_start)
