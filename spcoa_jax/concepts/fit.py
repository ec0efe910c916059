"""``fit``: many Gibbs chains at once (vmapped in fixed chunks, spread over the devices when there
are several: :mod:`spcoa_jax.rows`), each scored, and one selected."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from spcoa_jax.concepts.gibbs import (
    BACKGROUND,
    COIN,
    RARE,
    SAMPLERS,
    SWITCH_STARTS,
    X_SD,
    Chain,
    GibbsState,
    Trace,
    concepts_holding,
    log_joint_state,
    run_chain,
    sparse_words,
    words_bucket,
)
from spcoa_jax.concepts.hyper import Hyper
from spcoa_jax.concepts.hyperprior import BETA_BG_GRID, FIXED, HyperPrior
from spcoa_jax.concepts.likelihood import log_likelihood
from spcoa_jax.concepts.switch import max_repeat
from spcoa_jax.concepts.words import mi_word_weights
from spcoa_jax.errors import SpcoaError
from spcoa_jax.rows import run_rows

SELECTIONS = ("joint", "likelihood", "mi")
WORD_MODES = ("all", "mi", "switch", "templates")
SWITCH_MODES = ("switch", "templates")
"""The word models with a switch per token (:mod:`~spcoa_jax.concepts.switch`)."""


class ModelSpec(NamedTuple):
    """What the chains fit (static): the hyper-parameters, the word model (``WORD_MODES``),
    how C_t is drawn (``gibbs.SAMPLERS``), the hyper-priors, split–merge proposals a sweep, the
    switches' start (``gibbs.SWITCH_STARTS``), and whether positions take part (False: the
    words-only DPM, :func:`~spcoa_jax.concepts.dpm.dpm_spec`). The defaults are the commands'
    model (``spcoa learn``, ``spcoa run``): the template word model, the collapsed sampler, β0,
    V0 and β_bg on their hyper-priors, half the chains from the rarest words (chosen on CC4F
    with its positions moved: docs/log.md, 2026-12-25)."""

    hyper: Hyper = Hyper()
    words: str = "templates"
    sampler: str = "collapsed"
    prior: HyperPrior = HyperPrior(beta_bg=BETA_BG_GRID)
    positions: bool = True
    split_merge: int = 0
    switch_start: str = "rare"


class FitResult(NamedTuple):
    """Per-chain final samples and scores, and the index of the selected chain."""

    state: GibbsState           # leaves have a leading [chains] axis
    log_joint: jax.Array        # [chains] log p(x, O, C, i | h), Θ integrated out
    log_likelihood: jax.Array   # [chains] Σ_t log p(x_t, O_t | Θ)
    mutual_information: jax.Array  # [chains] I(word; concept) of the chain's word counts
    selected: int
    word_weights: jax.Array     # [V] weights the words' counts were fitted with (1 = as heard)
    trace: Trace | None = None  # [chains, iterations] per sweep (``fit(trace=True)``)


def word_concept_mutual_information(O, C, L: int):
    """I(w; C) in nats from the joint counts n_lv of words and concepts (the authors' criterion)."""
    n_lv = jax.nn.one_hot(C, L, dtype=jnp.float32).T @ O
    p = n_lv / jnp.maximum(n_lv.sum(), 1.0)
    outer = p.sum(1, keepdims=True) * p.sum(0, keepdims=True)
    return jnp.sum(jnp.where(p > 0, p * (jnp.log(jnp.where(p > 0, p, 1.0))
                                         - jnp.log(jnp.where(p > 0, outer, 1.0))), 0.0))


def log_position_prior(x, x_hat, x_sd: float):
    """Σ_t log N(x_t | x̂_t, x_sd² I): the prior of the positions that eq. 21 redraws."""
    D = x.shape[-1]
    return (-0.5 * jnp.sum((x - x_hat) ** 2) / x_sd ** 2
            - x.shape[0] * D * (jnp.log(x_sd) + 0.5 * jnp.log(2.0 * jnp.pi)))


CHAIN_CHUNK = 256
"""Chains vmapped together (:mod:`spcoa_jax.rows`): a fixed number, so a seed's chains are the
same numbers on any number of devices."""


def vocabulary_bucket(V: int) -> int:
    """The padded vocabulary size the chains run with: a power of two, at least 256. A chain
    compiles in tens of seconds (CPU) and every (trial, segmentation) discovers a different
    number of words; with these buckets a sweep compiles once or twice."""
    return max(256, 1 << max(V - 1, 0).bit_length())


def _chain(key, start, x, O, word_mask, *, hyper: Hyper, iterations: int, anneal: int,
           resample_x: bool, x_sd: float, chain: Chain):
    """One chain's final state, its three selection scores, and its trace (or None)."""
    s, trace = run_chain(key, x, O, hyper, iterations, anneal, resample_x, x_sd, word_mask, chain,
                         start)
    words = sparse_words(O, chain.words_per_utterance) if chain.switched else None
    lj = log_joint_state(s, O, hyper, word_mask, chain, words)
    if resample_x:
        lj = lj + log_position_prior(s.x, x, x_sd)
    return (s, lj, log_likelihood(s.theta, s.x, O),
            word_concept_mutual_information(O, s.C, hyper.L), trace)


def chain_of(spec: ModelSpec, O, trace: bool = False) -> Chain:
    """The static :class:`~spcoa_jax.concepts.gibbs.Chain` that runs ``spec`` on counts O (its
    shape buckets read from O)."""
    collapsed, switched = spec.sampler == "collapsed", spec.words in SWITCH_MODES
    return Chain(spec.sampler, words_bucket(O) if collapsed else 0, spec.prior,
                 max_repeat(O) if switched else 0,
                 count_bucket(O) if spec.prior != FIXED else 0, trace, spec.split_merge,
                 spec.hyper.G if spec.words == "templates" else 1)


def _fit_chains(keys, x, O, word_mask, spec: ModelSpec, iterations: int, anneal: int,
                resample_x: bool, x_sd: float, trace: bool = False):
    """:func:`_chain` for every key, spread over the devices."""
    return run_rows(_chain, keys, chain_starts(keys.shape[0], spec.switch_start),
                    chunk=min(keys.shape[0], CHAIN_CHUNK), shared=(x, O, word_mask),
                    hyper=spec.hyper, iterations=iterations, anneal=anneal,
                    resample_x=resample_x, x_sd=x_sd, chain=chain_of(spec, O, trace))


def chain_starts(chains: int, switch_start: str):
    """[chains] each chain's start (gibbs.BACKGROUND, COIN or RARE): ``"mixed"`` the odd chains
    from the coin, the even ones from the background; ``"rare"`` the odd ones from the coin and
    the even ones from the rarest words (:func:`~spcoa_jax.concepts.switch.rarest_word_start`)."""
    odd = jnp.arange(chains) % 2 == 1
    return {"mixed": jnp.where(odd, COIN, BACKGROUND), "background": jnp.full(chains, BACKGROUND),
            "coin": jnp.full(chains, COIN), "rare": jnp.where(odd, COIN, RARE)}[switch_start]


def count_bucket(O) -> int:
    """A bound on every count the hyper-priors' histograms see (data per cell, tokens per
    cell): max(N, tokens) rounded up to a power of two, at least 1,024, so that every corpus of
    up to 1,024 tokens shares one compile (a trial's segmentations each hear another number of
    tokens; the histogram's length costs 13 log-gammas per entry and sweep, little)."""
    most = max(int(O.shape[0]), int(jnp.sum(O)), 1024)
    return 1 << max(most - 1, 0).bit_length()


def chain_keys(key, chains: int):
    """Chain c's key is fold_in(key, c): the same chain gets the same draws on any device count."""
    return jax.vmap(lambda c: jax.random.fold_in(key, c))(jnp.arange(chains))


def fit(key, x, O, spec: ModelSpec = ModelSpec(), *, chains: int = 64, iterations: int = 100,
        anneal: int = 0, select: str = "joint", resample_x: bool = False, x_sd: float = X_SD,
        trace: bool = False) -> FitResult:
    """Run ``chains`` independent chains of ``iterations`` sweeps of the model ``spec`` on
    positions x [N, D] and bags of words O [N, V]; select by the collapsed joint (default), Θ's
    likelihood, or word–concept mutual information. ``spec.sampler`` draws C_t
    ``"collapsed"`` (W, φ, π integrated out) or ``"blocked"`` (eq. 13 as in the paper); see
    :mod:`~spcoa_jax.concepts.gibbs`. Without ``spec.positions`` x is not read (the DPM).

    ``spec.words``: ``"templates"`` (the default) is the background-switch word model
    (:mod:`~spcoa_jax.concepts.switch`; collapsed sampler, whole counts) with its background a
    mixture of ``hyper.G`` sentence templates, ``"switch"`` the same with one background,
    ``"all"`` the paper's (every word a concept word). ``spec.prior`` puts hyper-priors on β0,
    V0, α, γ, β_bg (:mod:`~spcoa_jax.concepts.hyperprior`; ``FIXED`` keeps ``hyper``'s values),
    and the chains are then scored with them averaged over their grids. ``trace`` records each
    chain's log joint and number of concepts after every sweep (``FitResult.trace``).
    ``spec.split_merge`` adds that many split–merge proposals of whole concepts to every sweep
    (collapsed sampler; :mod:`~spcoa_jax.concepts.split_merge`). ``spec.switch_start``: where
    the switch models' chains start (:func:`chain_starts`,
    :func:`~spcoa_jax.concepts.gibbs.init_state`).

    ``words="mi"`` first fits the positions alone (same chains and hyper-parameters), weights
    each word by its mutual information with the selected chain's position clusters
    (:func:`~spcoa_jax.concepts.words.mi_word_weights`), then fits the weighted counts.

    ``resample_x`` adds eq. 21's draw of the positions to every sweep, treating x as teaching
    positions known up to a localization error of ``x_sd`` metres (see
    :func:`~spcoa_jax.concepts.gibbs.resample_positions`); the chains are then scored with
    that prior included. The paper omits the step; off by default.

    The chains see O padded with never-heard words to :func:`vocabulary_bucket` columns (one
    compiled sweep for many vocabulary sizes); the padding is outside the vocabulary (no prior
    mass in W, no term in the scores), so the model is that of the V discovered words, and
    the result's log W and word weights are cut back to them.
    """
    _check_spec(spec, select)
    O = jnp.asarray(O, jnp.float32)
    x = (jnp.asarray(x, jnp.float32) if spec.positions
         else jnp.zeros((O.shape[0], 2), jnp.float32))
    if not x_sd > 0:
        raise SpcoaError(f"x_sd must be > 0 metres, got {x_sd}", key="x_sd")
    x_sd = float(x_sd)
    if x.ndim != 2 or O.ndim != 2 or x.shape[0] != O.shape[0] or x.shape[0] == 0:
        raise SpcoaError(f"expected x [N, D] and O [N, V] with the same N >= 1, got "
                         f"{x.shape} and {O.shape}", key="x/O")
    _check_word_model(O, spec)
    V = O.shape[1]
    O = jnp.pad(O, ((0, 0), (0, vocabulary_bucket(V) - V)))
    in_vocabulary = jnp.arange(O.shape[1]) < V
    weights = jnp.ones(O.shape[1], jnp.float32)
    if spec.words == "mi":
        key, k_positions = jax.random.split(key)
        place = _fit_chains(chain_keys(k_positions, chains), x, jnp.zeros_like(O), in_vocabulary,
                            spec, iterations, anneal, resample_x, x_sd)
        weights = mi_word_weights(O, place[0].i[jnp.argmax(place[1])], spec.hyper.K)
    state, lj, ll, mi, traced = _fit_chains(chain_keys(key, chains), x, O * weights,
                                            in_vocabulary, spec, iterations, anneal, resample_x,
                                            x_sd, trace)
    score = {"joint": lj, "likelihood": ll, "mi": mi}[select]
    theta = state.theta
    theta = theta._replace(log_W=theta.log_W[..., :V],
                           log_W0=None if theta.log_W0 is None else theta.log_W0[..., :V])
    state = state._replace(theta=theta)
    return FitResult(state, lj, ll, mi, int(jnp.argmax(score)), weights[:V], traced)


def _check_spec(spec: ModelSpec, select: str) -> None:
    """A clear error for a choice outside the model's (each names the setting's key)."""
    for value, choices, key, what in ((select, SELECTIONS, "select", "chain selection"),
                                      (spec.sampler, SAMPLERS, "sampler", "sampler"),
                                      (spec.switch_start, SWITCH_STARTS, "switch_start",
                                       "switch start"),
                                      (spec.words, WORD_MODES, "words", "word mode")):
        if value not in choices:
            raise SpcoaError(f"unknown {what} {value!r}; expected one of {choices}", key=key)
    if spec.split_merge and spec.sampler != "collapsed":
        raise SpcoaError("split-merge moves need sampler 'collapsed' (they score concepts with "
                         f"Θ integrated out), got {spec.sampler!r}", key="split_merge")
    if spec.split_merge < 0:
        raise SpcoaError(f"split_merge must be >= 0 proposals a sweep, got {spec.split_merge}",
                         key="split_merge")


def _check_word_model(O, spec: ModelSpec) -> None:
    words, sampler, prior = spec.words, spec.sampler, spec.prior
    whole = bool(jnp.all(O == jnp.round(O)))
    if words in SWITCH_MODES and sampler != "collapsed":
        raise SpcoaError(f"the {words!r} word model needs sampler 'collapsed' (its switches are "
                         f"drawn with W integrated out), got {sampler!r}", key="sampler")
    if words in SWITCH_MODES and not whole:
        raise SpcoaError("the switch word model counts whole tokens: expected integer word "
                         "counts in O", key="words")
    if prior.beta0 is not None and (words == "mi" or not whole):
        raise SpcoaError("β0's hyper-prior needs whole word counts; the 'mi' word weighting "
                         "makes them fractional (set its grid to None)", key="prior.beta0")


def selected_state(result: FitResult) -> GibbsState:
    """The selected chain's final state (no chain axis)."""
    return jax.tree.map(lambda a: a[result.selected], result.state)


def concepts_used(C, L: int):
    """Number of concepts holding at least one datum (one chain's C)."""
    return int(concepts_holding(jnp.asarray(C), L))


