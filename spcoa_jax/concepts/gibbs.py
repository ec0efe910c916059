"""The Gibbs sweep of Algorithm 1 over one chain: i_t (eq. 12), C_t (eq. 13), then
Θ = {W, μ, Σ, π, φ} from its conditional (eqs. 15, 17, 18, 20), and optionally x_t (eq. 21).
Batching over chains is the caller's ``vmap``.

C_t is drawn one of two ways (``sampler``):

* ``"blocked"``: eq. 13 as the paper samples it, every C_t at once given the drawn W, φ, π.
* ``"collapsed"``: each C_t in turn with W, φ and π integrated out (Dirichlet–multinomial
  predictives of the other data's counts), then Θ drawn given the new indices as before. This
  is a partially collapsed Gibbs sampler of the same posterior (C and (W, φ, π) are one block:
  p(C | i, O) p(W, φ, π | C, i, O)); as no step of it reads W, the sweeps skip W's L·V gamma
  variates and :func:`run_chain` draws W once, given the final indices. It mixes faster: the
  blocked step scores an utterance against a concept through that concept's drawn W_l, which
  for an empty or small concept is a Dir(β0) draw over the whole vocabulary, so utterances
  rarely move into it. It costs a sequential pass over the data per sweep, so the library's
  default stays the paper's blocked step (history: docs/log.md).

Two extensions ride on the collapsed sampler (:class:`Chain` selects them): the background-switch
word model (:mod:`~spcoa_jax.concepts.switch`), whose switches are drawn in the same pass, and
hyper-priors on β0, V0, α, γ (:mod:`~spcoa_jax.concepts.hyperprior`), drawn after the indices and
before Θ. The commands' default model uses both (``experiments.learning.model_spec``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from kernels.samplers import categorical, gaussian_information, gumbels, tiny_matmul, tiny_matvec
from spcoa_jax.concepts.hyper import (
    ABSENT_LOG_W,
    Hyper,
    Theta,
    counts,
    log_concept_predictive,
    sample_theta,
)
from spcoa_jax.concepts.hyperprior import (
    FIXED,
    HyperPrior,
    HyperValues,
    hyper_at,
    log_joint_marginal,
    sample_hyper,
    values_of,
)
from spcoa_jax.concepts.split_merge import split_merge
from spcoa_jax.concepts.switch import (
    background_table,
    concept_words,
    init_switches,
    init_templates,
    log_switch_evidence,
    rarest_word_start,
    sample_background,
    switch_concepts,
)

SAMPLERS = ("blocked", "collapsed")
SWITCH_STARTS = ("coin", "background", "mixed", "rare")
BACKGROUND, COIN, RARE = 0, 1, 2
"""Codes of a chain's start (:func:`init_state`)."""
X_SD = 0.1
"""Default sd (m) of eq. 21's prior N(x_t | x̂_t, x_sd² I) around the estimated positions."""
# fold_in numbers of the draws added after a key's split, apart from the split's own keys, so
# that adding them left the other draws as they were
TEMPLATES_KEY = 1    # init_state: the templates g_t, beside the switches' key
SPLIT_MERGE_KEY = 4  # sweep: the split-merge moves, beside the sweep's four keys
BACKGROUND_KEY = 1   # run_chain: W0 and λ, beside the final W's key


class GibbsState(NamedTuple):
    """One chain's state: the indices, the parameters they were drawn with, and the positions."""

    C: jax.Array          # [N] concept index C_t of each teaching datum (eq. 2)
    i: jax.Array          # [N] position-distribution index i_t (eq. 6)
    theta: Theta
    x: jax.Array          # [N, D] positions x_t: the teaching positions, or eq. 21's last draw
    precision: jax.Array  # [K, D, D] upper-triangular M_k, Σ_k⁻¹ = M_k M_kᵀ, drawn with theta
    switches: jax.Array | None  # [N, J] concept tokens of O_t's j-th word (switch model; else None)
    hyper_values: HyperValues   # the hyper-parameters the chain holds (drawn under a HyperPrior)
    template: jax.Array | None = None  # [N] sentence template g_t (switch model; else None)


def log_gaussian_precision(mu, M, x):
    """[N, K] log N(x_t | μ_k, Σ_k) with Σ_k⁻¹ = M_k M_kᵀ (M_k upper triangular): eq. 12's
    densities without factorising Σ_k again. Unrolled over the tiny D (see
    :func:`~kernels.samplers.tiny_matmul`), so XLA fuses it into one elementwise loop."""
    D = x.shape[-1]
    diff = [x[:, None, d] - mu[None, :, d] for d in range(D)]               # D × [N, K]
    maha = 0.0
    for e in range(D):
        white = sum(M[None, :, d, e] * diff[d] for d in range(e + 1))       # (Mᵀ (x - μ))_e
        maha = maha + white * white
    log_det = sum(jnp.log(M[:, d, d]) for d in range(D))                   # ½ log det Σ⁻¹
    return -0.5 * maha + log_det[None, :] - 0.5 * D * jnp.log(2.0 * jnp.pi)


class SparseWords(NamedTuple):
    """O [N, V] by rows as its J largest entries: the words of each utterance and their counts
    (count 0 pads rows with fewer than J distinct words)."""

    index: jax.Array  # [N, J] int32
    count: jax.Array  # [N, J]


def sparse_words(O, J: int) -> SparseWords:
    if J == 0:
        return SparseWords(jnp.zeros((O.shape[0], 0), jnp.int32), jnp.zeros((O.shape[0], 0)))
    count, index = jax.lax.top_k(O, J)
    return SparseWords(index.astype(jnp.int32), count)


def words_bucket(O) -> int:
    """J for :func:`sparse_words`: the most distinct words in an utterance, rounded up to a
    power of two (at least 8) so that corpora of similar utterances share one compile; 0 for
    an O without words (the positions-only stage of ``fit(..., words="mi")``)."""
    most = int(jnp.max(jnp.sum(jnp.asarray(O) > 0, axis=1), initial=0))
    return 0 if most == 0 else max(8, 1 << max(most - 1, 0).bit_length())


def collapsed_concepts(key, C, i, O, words: SparseWords, hyper: Hyper, word_power=1.0,
                       word_mask=None):
    """One pass of C_t ~ p(C_t | C_{-t}, i, O) for t = 1..N in turn, W, φ and π integrated out:

        (n_l + γ/L) · (n_{l,i_t} + α/K) / (n_l + α) · DirMult(O_t | n_{l·} + β0),

    all counts without datum t. A ``lax.scan`` over the data; each step touches only the J
    words of O_t (``words``), so it costs O(L·J), not O(L·V). The word counts are kept
    word-major, n_vl [V, L], and a step reads and writes O_t's J rows with dynamic slices: with
    an [L, V] table the batched gathers and scatters of its columns, not the arithmetic, set a
    step's time (on XLA:CPU). Then the Dirichlet–multinomial's 2·L·J log-gammas do, and
    :func:`~kernels.special.lgamma_positive` halves it against ``gammaln``. With J = 0 (no
    words) the word term is left out."""
    L, K = hyper.L, hyper.K
    N, J = words.index.shape
    V = O.shape[1] if word_mask is None else jnp.sum(word_mask)
    oc = jax.nn.one_hot(C, L, dtype=jnp.float32)
    tokens = jnp.sum(words.count, axis=1)
    gumbel = gumbels(key, (N, L))

    def _step(carry, t):
        C, n_l, n_kl, n_vl, n_lw = carry   # n_lw [L]: word tokens per concept, Σ_v n_vl
        k, c_old = i[t], C[t]
        old = jax.nn.one_hot(c_old, L, dtype=jnp.float32)
        n_l, n_lw = n_l - old, n_lw - tokens[t] * old
        rows = None
        if J:
            idx, cnt = words.index[t], words.count[t][:, None]
            rows = jnp.stack([jax.lax.dynamic_index_in_dim(n_vl, idx[j], keepdims=False)
                              for j in range(J)]) - cnt * old                # [J, L]
        logits = log_concept_predictive(hyper, n_l, n_kl[k] - old, rows, n_lw,
                                        words.count[t], tokens[t], V, word_power)
        c_new = jnp.argmax(logits + gumbel[t]).astype(C.dtype)
        new = jax.nn.one_hot(c_new, L, dtype=jnp.float32)
        if J:
            rows = rows + cnt * new
            for j in range(J):
                n_vl = jax.lax.dynamic_update_index_in_dim(n_vl, rows[j], idx[j], 0)
        n_kl = n_kl.at[k, c_old].add(-1.0).at[k, c_new].add(1.0)
        return (C.at[t].set(c_new), n_l + new, n_kl, n_vl, n_lw + tokens[t] * new), None

    n_vl = O.T @ oc
    start = (C, oc.sum(0), jax.nn.one_hot(i, K, dtype=jnp.float32).T @ oc, n_vl,
             n_vl.sum(axis=0))
    return jax.lax.scan(_step, start, jnp.arange(N))[0][0]


def _theta_given_indices(key, x, O, C, i, hyper: Hyper, word_power, word_mask):
    c = counts(x, O, C, i, hyper.L, hyper.K)
    return sample_theta(key, c._replace(n_lv=word_power * c.n_lv), hyper, word_mask)


class Chain(NamedTuple):
    """What a chain runs with besides the data (static): how C_t is drawn, the word model, the
    hyper-priors (built from a :class:`~spcoa_jax.concepts.fit.ModelSpec` by
    :func:`~spcoa_jax.concepts.fit.chain_of`). ``max_repeat`` > 0 selects the background-switch
    word model (:mod:`~spcoa_jax.concepts.switch`; the collapsed sampler only,
    :attr:`switched`), with that many tokens of one word in one utterance at most;
    ``max_count`` bounds every count (the hyper-priors' histograms); ``trace`` records every
    sweep's :class:`Trace`; ``split_merge`` > 0 adds that
    many split–merge proposals of whole concepts after each sweep's C_t (collapsed sampler
    only, :mod:`~spcoa_jax.concepts.split_merge`); ``templates``: the switch model's background
    as a mixture of that many sentence templates (1: one background;
    :mod:`~spcoa_jax.concepts.switch`)."""

    sampler: str = "blocked"
    words_per_utterance: int = 8
    prior: HyperPrior = FIXED
    max_repeat: int = 0
    max_count: int = 0
    trace: bool = False
    split_merge: int = 0
    templates: int = 1

    @property
    def switched(self) -> bool:
        """Whether the chain runs the background-switch word model (a switch per token)."""
        return self.max_repeat > 0


class Trace(NamedTuple):
    """Per sweep of one chain: what the label-invariant diagnostics read (split-R̂ across
    chains: :func:`~spcoa_jax.concepts.diagnostics.split_rhat`)."""

    log_joint: jax.Array  # [iterations] :func:`log_joint_state` after each sweep
    concepts: jax.Array   # [iterations] concepts holding at least one datum


def log_joint_state(state: GibbsState, O, hyper: Hyper, word_mask=None, chain: Chain = Chain(),
                    words: SparseWords | None = None):
    """log p(x, O, C, i (, s) | h) of the state's indices with Θ integrated out, each hyper-
    parameter of ``chain.prior`` averaged over its grid: the score chains are selected by."""
    concept = _concept_table(O, words, state.switches)
    lj = log_joint_marginal(state.x, concept, state.C, state.i, hyper, chain.prior, word_mask,
                            chain.max_count)
    if chain.switched:  # what the background, its templates and the switches add
        lj = lj + log_switch_evidence(O, concept, hyper, word_mask, state.template,
                                      chain.templates, chain.prior.beta_bg, chain.max_count)
    return lj


def concepts_holding(C, L: int):
    """Number of concepts holding at least one datum, for C [..., N] (batched over chains)."""
    return jnp.sum(jnp.any(jax.nn.one_hot(C, L, dtype=jnp.bool_), axis=-2), axis=-1)


def _concept_table(O, words: SparseWords | None, s):
    """The word counts the concepts' W_l are drawn from: O, or its concept tokens."""
    return O if s is None else concept_words(words.index, s, O.shape[1])


def _split_merge_moves(key, C, i, index, count, width: int, hyper: Hyper, attempts: int,
                       word_power, word_mask):
    """``attempts`` split–merge proposals in turn (a rolled loop: one copy of the move)."""
    V = width if word_mask is None else jnp.sum(word_mask)

    def _one(C, k):
        return split_merge(k, C, i, index, count, width, V, hyper, word_mask, word_power)[0], None

    return jax.lax.scan(_one, C, jax.random.split(key, attempts))[0]


def resample_positions(key, x_hat, i, mu, M, x_sd: float):
    """x_t ~ N(x_t | x̂_t, x_sd² I) N(x_t | μ_{i_t}, Σ_{i_t}) (normalised): eq. 21 with the
    motion and sensor terms p(x_{t+1} | x_t, u) p(z_t | x_t) p(x_t | x_{t-1}, u) replaced by a
    Gaussian of the localization error around the teaching position x̂_t, the only trace of
    them the sweep has. The product of two Gaussians is drawn exactly in information form."""
    D = x_hat.shape[-1]
    P_i = tiny_matmul(M, jnp.swapaxes(M, -1, -2))[i]                       # Σ_{i_t}⁻¹ [N, D, D]
    h = x_hat / x_sd ** 2 + tiny_matvec(P_i, mu[i])
    return gaussian_information(key, P_i + jnp.eye(D) / x_sd ** 2, h)


def indifferent_theta(L: int, K: int, V: int, D: int, word_mask=None) -> tuple[Theta, jax.Array]:
    """(Θ, M) that prefers nothing: uniform π, φ_l and W_l (over the vocabulary), every
    position distribution N(0, I). A sweep from it draws every i_t (and, blocked, every C_t)
    uniformly: the random start, without a draw of Θ (one fewer sampler in the compiled chain,
    seconds of XLA's time)."""
    log_W = jnp.full((L, V), -jnp.log(V if word_mask is None else jnp.sum(word_mask)))
    if word_mask is not None:
        log_W = jnp.where(word_mask, log_W, ABSENT_LOG_W)
    eye = jnp.broadcast_to(jnp.eye(D, dtype=jnp.float32), (K, D, D))
    theta = Theta(log_W=log_W, mu=jnp.zeros((K, D)), Sigma=eye,
                  log_phi=jnp.full((L, K), -jnp.log(K)), log_pi=jnp.full(L, -jnp.log(L)))
    return theta, eye


def init_state(key, x, O, hyper: Hyper, word_mask=None, chain: Chain = Chain(),
               words: SparseWords | None = None, start=COIN) -> GibbsState:
    """A random start: C_t uniform over L and Θ indifferent (:func:`indifferent_theta`), so
    that the first sweep's i_t are uniform over K (``word_mask [V]``: the vocabulary, when O's
    columns are padded). Under the switch model each token's switch starts as a fair coin
    (``coin``, a traced bool, so that chains of both starts share one program), or else every
    token as a background word: then no chain forms concepts around sentence templates and
    the chains agree far more, but the selected chains scored no better on the development
    data (docs/log.md, 2026-12-21)."""
    k_C, k_s = jax.random.split(key)
    N = x.shape[0]
    C = jax.random.randint(k_C, (N,), 0, hyper.L, dtype=jnp.int32)
    s = g = None
    if chain.switched:
        s = jnp.where(start == COIN, init_switches(k_s, words.count, chain.max_repeat),
                      jnp.zeros_like(words.count))
        g = init_templates(jax.random.fold_in(k_s, TEMPLATES_KEY), N, chain.templates)
        C_rare, s_rare = rarest_word_start(words.index, words.count, O.shape[1], hyper.L)
        C, s = jnp.where(start == RARE, C_rare, C), jnp.where(start == RARE, s_rare, s)
    theta, M = indifferent_theta(hyper.L, hyper.K, O.shape[1], x.shape[1], word_mask)
    return GibbsState(C, jnp.zeros(N, jnp.int32), theta, x, M, s, values_of(hyper), g)


def sweep(key, state: GibbsState, x, O, hyper: Hyper, word_power=1.0, resample_x: bool = False,
          x_sd: float = X_SD, word_mask=None, words: SparseWords | None = None,
          chain: Chain = Chain()) -> GibbsState:
    """One sweep in the paper's order; ``word_power`` < 1 tempers the words' likelihood
    (used only while annealing; 1 is the paper's sampler). With ``resample_x`` the positions
    are redrawn last (eq. 21, see :func:`resample_positions`) around the teaching positions x.
    With ``words`` (O's sparse rows) C_t is drawn collapsed (:func:`collapsed_concepts`, or
    with the switches, :func:`~spcoa_jax.concepts.switch.switch_concepts`), without, blocked
    (eq. 13). Under ``chain.prior`` the hyper-parameters are drawn given the new indices, just
    before Θ (:func:`~spcoa_jax.concepts.hyperprior.sample_hyper`)."""
    k_i, k_C, k_theta, k_x = jax.random.split(key, 4)
    h = hyper_at(hyper, state.hyper_values, chain.prior)
    theta, s, g = state.theta, state.switches, state.template
    # eq. 12: i_t ∝ N(x_t | μ_k, Σ_k) φ_{C_t, k}
    i = categorical(k_i, log_gaussian_precision(theta.mu, state.precision, state.x)
                    + theta.log_phi[state.C])
    if words is None:  # eq. 13: C_t ∝ Mult(O_t | W_l) φ_{l, i_t} π_l
        C = categorical(k_C, word_power * (O @ theta.log_W.T) + theta.log_phi[:, i].T
                        + theta.log_pi)
    elif chain.switched:
        V = O.shape[1] if word_mask is None else jnp.sum(word_mask)
        C, s, g = switch_concepts(k_C, state.C, i, s, g, words.index, words.count, O.shape[1],
                                  V, h, chain.max_repeat, chain.templates, word_power)
    else:
        C = collapsed_concepts(k_C, state.C, i, O, words, h, word_power, word_mask)
    if words is not None and chain.split_merge and C.shape[0] > 1:
        concept_count = words.count if s is None else s   # the switch model: concept tokens
        C = _split_merge_moves(jax.random.fold_in(key, SPLIT_MERGE_KEY), C, i, words.index,
                               concept_count, O.shape[1], h, chain.split_merge, word_power,
                               word_mask)
    values = state.hyper_values
    c = counts(state.x, _concept_table(O, words, s), C, i, hyper.L, hyper.K)
    if chain.prior != FIXED:
        k_theta, k_h = jax.random.split(k_theta)
        background = None if s is None else background_table(
            O, _concept_table(O, words, s), g, chain.templates)
        values = sample_hyper(k_h, c, h, values, chain.prior, word_mask, chain.max_count,
                              background)
        h = hyper_at(hyper, values, chain.prior)
    # the collapsed sweep never reads W: it is drawn once, by run_chain
    theta, M = sample_theta(k_theta, c._replace(n_lv=word_power * c.n_lv), h, word_mask,
                            words is None)
    if words is not None:
        theta = theta._replace(log_W=state.theta.log_W)
    positions = (resample_positions(k_x, x, i, theta.mu, M, x_sd) if resample_x else state.x)
    return GibbsState(C, i, theta, positions, M, s, values, g)


def run_chain(key, x, O, hyper: Hyper, iterations: int, anneal: int = 0,
              resample_x: bool = False, x_sd: float = X_SD, word_mask=None,
              chain: Chain = Chain(), start=COIN) -> tuple[GibbsState, Trace | None]:
    """A random start followed by ``iterations`` sweeps; the first ``anneal`` of them raise the
    words' likelihood to a power rising linearly to 1, so the early sweeps organise the
    concepts around positions before the phrase words can lock them in. ``chain`` says how
    (:class:`Chain`); the collapsed sampler reads each O_t's ``words_per_utterance`` (J)
    largest entries, so J must be at least the most distinct words of an utterance
    (:func:`words_bucket`); ``start``: the chain's start (:func:`init_state`). Returns the
    final state and, with ``chain.trace``, its :class:`Trace` (else None)."""
    k_init, k_run = jax.random.split(key)
    words = (sparse_words(O, chain.words_per_utterance) if chain.sampler == "collapsed"
             else None)
    state = init_state(k_init, x, O, hyper, word_mask, chain, words, start)
    power = jnp.minimum(1.0, (jnp.arange(iterations, dtype=jnp.float32) + 1.0) / max(anneal, 1))

    def _step(s, j):
        s = sweep(jax.random.fold_in(k_run, j), s, x, O, hyper, power[j], resample_x, x_sd,
                  word_mask, words, chain)
        if not chain.trace:
            return s, None
        return s, Trace(log_joint_state(s, O, hyper, word_mask, chain, words),
                        concepts_holding(s.C, hyper.L))

    state, trace = jax.lax.scan(_step, state, jnp.arange(iterations))
    if chain.sampler == "collapsed":  # its sweeps leave W as drawn at the start: draw it given C, i
        k_W = jax.random.fold_in(k_run, iterations)
        h = hyper_at(hyper, state.hyper_values, chain.prior)
        concept = _concept_table(O, words, state.switches)
        theta, M = _theta_given_indices(k_W, state.x, concept, state.C, state.i, h, power[-1],
                                        word_mask)
        if chain.switched:
            log_W0, log_lambda = sample_background(
                jax.random.fold_in(k_W, BACKGROUND_KEY), O, concept, h,
                True if word_mask is None else word_mask, state.template, chain.templates)
            theta = theta._replace(log_W0=log_W0, log_lambda=log_lambda)
        state = state._replace(theta=theta, precision=M)
    return state, trace
