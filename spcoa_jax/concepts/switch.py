"""The background-switch word model: every heard word token is either a concept word, drawn
from its concept's W_l, or a background word, drawn from one distribution W_0 that all places
share (the phrase words of every sentence: ここ, が, です, ...):

    λ ~ Beta(a, b),  s_tn ~ Bernoulli(λ),  w_tn ~ W_{C_t} if s_tn else W_0,  W_0 ~ Dir(β_bg).

Phrase words are shared by every place, so the model explains them once, instead of letting
them pull concepts towards sentence templates (what the paper's word model does on real
speech) or weighting them away by hand (``words="mi"``). Everything stays conjugate: with W,
W_0 and λ integrated out, C_t and the switches are drawn exactly from their collapsed
conditionals, one datum at a time (:func:`switch_concepts`). A token's marginal,
λ W_l + (1 − λ) W_0, is Θ's word model wherever Θ scores heard words (eq. 23,
:func:`token_log_W`); the concept part W_l alone names a place.

The switches are kept per (utterance, distinct word): s_tj ≤ c_tj concept tokens among the
c_tj tokens of word j in O_t (the tokens of one word in one utterance are exchangeable).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.scipy.special import gammaln

from kernels.samplers import log_gamma, uniforms
from kernels.special import lgamma_positive
from spcoa_jax.concepts.hyper import ABSENT_LOG_W, Hyper


def _gumbel(key, shape):
    return -jnp.log(-jnp.log(uniforms(key, shape)))


def _rising(x, k):
    """log of the rising factorial x (x+1) … (x+k−1) = log Γ(x + k) − log Γ(x), x > 0."""
    return lgamma_positive(x + k) - lgamma_positive(x)


def max_repeat(O) -> int:
    """Most tokens of one word in one utterance, rounded up to a power of two, at least 4: the
    switch draw's number of outcomes (one compile for the corpora of similar utterances)."""
    most = int(jnp.max(jnp.asarray(O), initial=1))
    return 1 << max(most - 1, 3).bit_length()


def init_switches(key, count, repeat: int):
    """s_tj ~ Binomial(c_tj, 1/2): each token's switch a fair coin (the DPM's start)."""
    u = uniforms(key, count.shape + (repeat,))
    return jnp.sum((u < 0.5) & (jnp.arange(repeat) < count[..., None]), axis=-1).astype(count.dtype)


def concept_words(index, s, width: int):
    """[N, width] the concept tokens as a count table (the background ones are O minus it)."""
    N = index.shape[0]
    return jnp.zeros((N, width), s.dtype).at[jnp.arange(N)[:, None], index].add(s)


def switch_concepts(key, C, i, s, index, count, width: int, V, hyper: Hyper, repeat: int,
                    word_power=1.0):
    """One pass over t = 1..N in turn: C_t ~ p(C_t | C_{-t}, i, s, O), then each switch s_tj ~
    p(s_tj | C, s_{-tj}, O), all of W, W_0, λ, φ, π integrated out. The concept step is the
    collapsed sampler's (:func:`~spcoa_jax.concepts.gibbs.collapsed_concepts`) on the concept
    tokens only; the switch step weighs the c_tj tokens' split into o concept and c_tj − o
    background tokens, o = 0 .. c_tj, by

        C(c, o) · (a + S_1)^(o) (b + S_0)^(c−o) · (n_{C_t,w} + β0)^(o) / (n_{C_t} + Vβ0)^(o)
                · (m_w + β_bg)^(c−o) / (m + Vβ_bg)^(c−o)

    (x^(k): rising factorial; S_1, S_0 concept and background tokens, n concept and m background
    word counts, all without the tokens being drawn). ``width`` is O's number of columns and ``V``
    the vocabulary size (fewer where the columns are padded). Returns (C, s).
    """
    L, K = hyper.L, hyper.K
    N, J = index.shape
    gumbel = _gumbel(key, (N, L + J * (repeat + 1)))   # one sampler call: one piece of program
    gumbel_C, gumbel_s = gumbel[:, :L], gumbel[:, L:].reshape(N, J, repeat + 1)
    outcomes = jnp.arange(repeat + 1, dtype=jnp.float32)
    # log C(c, o) for every count c and outcome o (−inf where o > c, never drawn)
    c_all = outcomes[:, None]
    log_binomial = jnp.where(outcomes[None, :] <= c_all,
                             gammaln(c_all + 1.0) - gammaln(outcomes + 1.0)
                             - gammaln(jnp.maximum(c_all - outcomes, 0.0) + 1.0), -jnp.inf)
    oc = jax.nn.one_hot(C, L, dtype=jnp.float32)
    concept = concept_words(index, s, width)
    n_vl = concept.T @ oc                                       # [V, L] concept tokens
    m_v = jnp.zeros(n_vl.shape[0]).at[index.reshape(-1)].add((count - s).reshape(-1))

    def _step(carry, t):
        C, s, n_l, n_kl, n_vl, n_lw, m_v = carry
        k, c_old = i[t], C[t]
        idx, cnt, s_t = index[t], count[t], s[t]
        old = jax.nn.one_hot(c_old, L, dtype=jnp.float32)
        n_l, n_lw = n_l - old, n_lw - jnp.sum(s_t) * old
        rows = jnp.stack([jax.lax.dynamic_index_in_dim(n_vl, idx[j], keepdims=False)
                          for j in range(J)]) - s_t[:, None] * old          # [J, L]
        background = m_v[idx] - (cnt - s_t)                                  # [J]
        logits = (jnp.log(n_l + hyper.gamma / L) + jnp.log(n_kl[k] - old + hyper.alpha / K)
                  - jnp.log(n_l + hyper.alpha))
        a = jnp.maximum(rows, 0.0) + hyper.beta0
        A = jnp.maximum(n_lw, 0.0) + V * hyper.beta0
        logits = logits + word_power * (
            jnp.sum(lgamma_positive(a + s_t[:, None]) - lgamma_positive(a), axis=0)
            + lgamma_positive(A) - lgamma_positive(A + jnp.sum(s_t)))
        c_new = jnp.argmax(logits + gumbel_C[t]).astype(C.dtype)
        new = jax.nn.one_hot(c_new, L, dtype=jnp.float32)
        own = rows @ new                              # [J] concept counts of c_new, without t
        n_c = n_lw @ new                              # concept tokens of c_new, without t
        S1 = jnp.sum(n_lw)                            # concept tokens of every datum but t
        S0 = jnp.sum(m_v) - jnp.sum(cnt - s_t)        # background tokens of every datum but t

        def _switch(totals, word):  # one word's split, given the splits drawn before it
            n_c, S1, S0 = totals
            c, own_j, background_j, gumbel = word
            rest = jnp.maximum(c - outcomes, 0.0)
            lp = (log_binomial[c.astype(jnp.int32)]
                  + _rising(hyper.lambda_a + S1, outcomes) + _rising(hyper.lambda_b + S0, rest)
                  + _rising(own_j + hyper.beta0, outcomes) - _rising(n_c + V * hyper.beta0,
                                                                     outcomes)
                  + _rising(background_j + hyper.beta_bg, rest)
                  - _rising(S0 + V * hyper.beta_bg, rest))
            o = jnp.argmax(lp + gumbel).astype(jnp.float32)
            return (n_c + o, S1 + o, S0 + c - o), o

        # a rolled loop over the J words: unrolled, each copy of the log-gammas is seconds of
        # compiling, and the loop's overhead is small beside a step over many chains
        _, drawn = jax.lax.scan(_switch, (n_c, S1, S0), (cnt, own, background, gumbel_s[t]))
        s_new = drawn.astype(s.dtype)
        rows = rows + s_new[:, None] * new
        for j in range(J):
            n_vl = jax.lax.dynamic_update_index_in_dim(n_vl, rows[j], idx[j], 0)
        m_v = m_v.at[idx].set(background + cnt - s_new)
        n_kl = n_kl.at[k, c_old].add(-1.0).at[k, c_new].add(1.0)
        return (C.at[t].set(c_new), s.at[t].set(s_new), n_l + new, n_kl, n_vl,
                n_lw + jnp.sum(s_new) * new, m_v), None

    start = (C, s, oc.sum(0), jax.nn.one_hot(i, K, dtype=jnp.float32).T @ oc, n_vl,
             n_vl.sum(axis=0), m_v)
    C, s = jax.lax.scan(_step, start, jnp.arange(N))[0][:2]
    return C, s


def log_switch_evidence(O, concept, hyper: Hyper, word_mask):
    """log p(background words, switches | h) with W_0 and λ integrated out, the binomial
    coefficients of the (utterance, word) splits included: what the switch model adds to the
    collapsed joint (the concept words' Dirichlet–multinomials are the usual term)."""
    background = O - concept
    if word_mask is None:
        word_mask = jnp.ones(O.shape[1], bool)
    m_v = jnp.where(word_mask, background.sum(0), 0.0)
    V = jnp.sum(word_mask)
    S1, S0 = jnp.sum(concept), jnp.sum(background)
    a, b = hyper.lambda_a, hyper.lambda_b
    beta_bernoulli = (gammaln(a + S1) + gammaln(b + S0) - gammaln(a + b + S1 + S0)
                      + gammaln(a + b) - gammaln(a) - gammaln(b))
    dirmult = (gammaln(V * hyper.beta_bg) - gammaln(V * hyper.beta_bg + jnp.sum(m_v))
               + jnp.sum(jnp.where(word_mask, gammaln(m_v + hyper.beta_bg)
                                   - gammaln(hyper.beta_bg), 0.0)))
    splits = jnp.sum(gammaln(O + 1.0) - gammaln(concept + 1.0) - gammaln(background + 1.0))
    return beta_bernoulli + dirmult + splits


def sample_background(key, O, concept, hyper: Hyper, word_mask):
    """(log W_0 [V], log λ) ~ their conditionals given the switches: Dir(β_bg + m), and
    Beta(a + S_1, b + S_0) as a ratio of two gamma variates."""
    background = jnp.where(word_mask, (O - concept).sum(0), 0.0)
    shapes = jnp.concatenate([hyper.beta_bg + background,
                              jnp.stack([hyper.lambda_a + jnp.sum(concept),
                                         hyper.lambda_b + jnp.sum(background)])])
    g = log_gamma(key, shapes)
    log_W0 = jnp.where(word_mask, g[:-2], -jnp.inf)
    log_W0 = jnp.where(word_mask, log_W0 - jax.scipy.special.logsumexp(log_W0), ABSENT_LOG_W)
    log_lambda = g[-2] - jnp.logaddexp(g[-2], g[-1])
    return log_W0, log_lambda
