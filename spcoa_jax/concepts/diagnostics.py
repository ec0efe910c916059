"""Label-invariant diagnostics of many Gibbs chains: split-R̂ of a scalar trace (the log joint,
the number of concepts), the co-clustering of C_t across chains and how well the selected
chain agrees with the others, and the selected chain's log joint against the best other one.

Concept labels are exchangeable, so a chain's C_t is compared to another's only through
label-free quantities (co-clustering, ARI), never label by label."""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from scipy.special import ndtri
from scipy.stats import rankdata

from spcoa_jax.errors import SpcoaError
from spcoa_jax.metrics import ari


def split_rhat(trace, rank: bool = False) -> float:
    """Split-R̂ of a trace [chains, draws] (Gelman et al., BDA3 §11.4): each chain cut into
    halves, R̂ = √(var⁺ / W) with W the mean within-half variance and
    var⁺ = (n−1)/n · W + B/n, B/n the variance of the half means. ``rank=True`` first replaces
    the draws by the normal scores of their ranks over all chains (Vehtari et al. 2021, eq. 14;
    the bulk R̂, robust to heavy tails and invariant to monotone maps of the trace).

    Every draw equal gives 1.0 (nothing to tell apart); halves each constant but at different
    values (chains stuck, as the number of concepts often is) give inf."""
    trace = np.asarray(trace, np.float64)
    if trace.ndim != 2 or trace.shape[1] < 4:
        raise SpcoaError(f"a trace is [chains, draws ≥ 4], got shape {trace.shape}", key="trace")
    if rank:
        ranks = rankdata(trace, method="average").reshape(trace.shape)
        trace = ndtri((ranks - 0.375) / (trace.size - 0.25))
    n = trace.shape[1] // 2
    halves = np.concatenate([trace[:, :n], trace[:, -n:]])          # [2·chains, n]
    W = halves.var(axis=1, ddof=1).mean()
    B_over_n = halves.mean(axis=1).var(ddof=1)
    if W == 0:
        return 1.0 if B_over_n == 0 else float("inf")
    return float(np.sqrt(((n - 1) / n * W + B_over_n) / W))


def coclustering(C) -> np.ndarray:
    """[N, N] share of chains that put t and u in the same concept, from C [chains, N]."""
    C = np.asarray(C)
    return (C[:, :, None] == C[:, None, :]).mean(axis=0)


class Agreement(NamedTuple):
    """How far the chains agree on the partition C_t (ARI, 1 = the same partition)."""

    selected: float   # mean ARI of the selected chain against each other chain
    pairwise: float   # mean ARI over all pairs of chains
    coclustering: float  # mean |selected chain's co-clustering − all chains'| over pairs t ≠ u


@partial(jax.jit, static_argnums=1)
def _ari_matrix(C, n: int):
    """[chains, chains] ARI of every pair of rows of C (values < n)."""
    return jax.vmap(lambda a: jax.vmap(lambda b: ari(a, b, n, n))(C))(C)


def coclustering_agreement(C, selected: int, n: int | None = None) -> Agreement:
    """Agreement of the chains' C [chains, N]: of ``selected`` with the others and among all
    pairs (NaN with a single chain), and the distance of its co-clustering from the chains'
    mean co-clustering matrix (:func:`coclustering`)."""
    C = np.asarray(C)
    chains, N = C.shape
    # ``n`` (the number of concepts L, a bound on C) keeps one compile for every fit
    A = np.asarray(_ari_matrix(jnp.asarray(C, jnp.int32), n or int(C.max()) + 1))
    others = np.arange(chains) != selected
    upper = np.triu_indices(chains, 1)
    own = C[selected][:, None] == C[selected][None, :]
    off = ~np.eye(N, dtype=bool)
    nan = float("nan")
    return Agreement(float(A[selected, others].mean()) if chains > 1 else nan,
                     float(A[upper].mean()) if chains > 1 else nan,
                     float(np.abs(own - coclustering(C))[off].mean()) if N > 1 else 0.0)


def selection_gap(log_joint, selected: int) -> float:
    """The selected chain's log joint [chains] minus the best of the other chains: negative
    when selection passed over a more probable chain; NaN with a single chain."""
    log_joint = np.asarray(log_joint, np.float64)
    others = np.delete(log_joint, selected)
    return float(log_joint[selected] - others.max()) if others.size else float("nan")
