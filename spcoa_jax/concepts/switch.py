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

**Templates** (``templates`` = G > 1, ``words="templates"``): the background is itself a mixture
of G sentence templates, each utterance with a template of its own, drawn apart from its place:

    ρ ~ Dir(η/G),  g_t ~ ρ,  w_tn ~ W_{C_t} if s_tn else ψ_{g_t},  ψ_g ~ Dir(β_bg).

With one shared W_0, a partition of the utterances by how they are said ("ここ は X です" against
"X だ よ") explains the phrase words better than a partition by place, and wherever positions are
weak it wins: the concepts become templates (issue 32, docs/log.md 2026-12-25). With templates
the phrase words' structure is explained by g_t, which knows nothing of positions, so the
concepts are left the words that go with a place. G = 1 is the switch model above, draw for draw.
Θ keeps the background's marginal W_0 = Σ_g ρ_g ψ_g (the tokens of one utterance then count as
independent background words where Θ scores heard words: the template's coupling is dropped
there, a term nearly equal for every concept).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.scipy.special import gammaln

from kernels.samplers import gumbels, log_gamma, uniforms
from kernels.special import lgamma_positive
from spcoa_jax.concepts.hyper import (
    ABSENT_LOG_W,
    Hyper,
    log_concept_predictive,
    log_dirichlet_multinomial,
)
from spcoa_jax.concepts.hyperprior import background_grid_evidence, log_mean_on_grid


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


def rarest_word_start(index, count, width: int, L: int):
    """(C [N], s [N, J]): each utterance in a concept of its rarest word (the word heard in the
    fewest utterances, a name rather than a phrase word), that word's tokens its concept tokens,
    the rest background; distinct rarest words get distinct concepts (mod L). A start of the
    chains that puts the names where the template model wants them, for the sampler to refine."""
    N, J = index.shape
    present = count > 0
    df = jnp.zeros(width).at[index.reshape(-1)].add(present.reshape(-1))  # utterances per word
    j = jnp.argmin(jnp.where(present, df[index], jnp.inf), axis=1)            # [N]
    rarest = jnp.take_along_axis(index, j[:, None], 1)[:, 0]
    is_rarest = jnp.zeros(df.shape, bool).at[rarest].set(True)
    rank = jnp.cumsum(is_rarest) - 1
    s = jnp.where(jnp.arange(J)[None, :] == j[:, None], count, 0).astype(count.dtype)
    return (rank[rarest] % L).astype(jnp.int32), s


def concept_words(index, s, width: int):
    """[N, width] the concept tokens as a count table (the background ones are O minus it)."""
    N = index.shape[0]
    return jnp.zeros((N, width), s.dtype).at[jnp.arange(N)[:, None], index].add(s)


def init_templates(key, N: int, templates: int):
    """g_t uniform over the G templates (all 0 with one background)."""
    return jax.random.randint(key, (N,), 0, templates, dtype=jnp.int32)


def background_table(O, concept, g, templates: int):
    """[G, V] the background tokens of each template (O minus the concept tokens, by g_t)."""
    return jax.nn.one_hot(g, templates, dtype=jnp.float32).T @ (O - concept)


def switch_concepts(key, C, i, s, g, index, count, width: int, V, hyper: Hyper, repeat: int,
                    templates: int = 1, word_power=1.0):
    """One pass over t = 1..N in turn: C_t ~ p(C_t | C_{-t}, i, s, O), then (with G =
    ``templates`` > 1) the template g_t ~ p(g_t | g_{-t}, s, O), then each switch s_tj ~
    p(s_tj | C, g, s_{-tj}, O), all of W, ψ, ρ, λ, φ, π integrated out. The concept step is the
    collapsed sampler's (:func:`~spcoa_jax.concepts.gibbs.collapsed_concepts`) on the concept
    tokens only, the template step its twin on the background tokens, (u_g + η/G) ·
    DirMult(b_t | m_g· + β_bg); the switch step weighs the c_tj tokens' split into o concept and
    c_tj − o background tokens, o = 0 .. c_tj, by

        C(c, o) · (a + S_1)^(o) (b + S_0)^(c−o) · (n_{C_t,w} + β0)^(o) / (n_{C_t} + Vβ0)^(o)
                · (m_{g_t,w} + β_bg)^(c−o) / (m_{g_t} + Vβ_bg)^(c−o)

    (x^(k): rising factorial; S_1, S_0 concept and background tokens, n concept and m the
    template's background word counts, u_g utterances per template, all without the tokens
    being drawn). ``width`` is O's number of columns and ``V`` the vocabulary size (fewer where
    the columns are padded). G = 1 draws what the switch model always drew. Returns (C, s, g).
    """
    L, K, G = hyper.L, hyper.K, templates
    N, J = index.shape
    n_s = J * (repeat + 1)
    # one sampler call: one piece of program (the templates' columns last, so that G = 1 draws
    # what the switch model always drew)
    gumbel = gumbels(key, (N, L + n_s + (G if G > 1 else 0)))
    gumbel_C, gumbel_s = gumbel[:, :L], gumbel[:, L:L + n_s].reshape(N, J, repeat + 1)
    gumbel_g = gumbel[:, L + n_s:]
    outcomes = jnp.arange(repeat + 1, dtype=jnp.float32)
    # log C(c, o) for every count c and outcome o (−inf where o > c, never drawn)
    c_all = outcomes[:, None]
    log_binomial = jnp.where(outcomes[None, :] <= c_all,
                             gammaln(c_all + 1.0) - gammaln(outcomes + 1.0)
                             - gammaln(jnp.maximum(c_all - outcomes, 0.0) + 1.0), -jnp.inf)
    oc = jax.nn.one_hot(C, L, dtype=jnp.float32)
    og = jax.nn.one_hot(g, G, dtype=jnp.float32)
    concept = concept_words(index, s, width)
    n_vl = concept.T @ oc                                          # [V, L] concept tokens
    m_vg = (concept_words(index, count, width) - concept).T @ og   # [V, G] background tokens

    def _step(carry, t):
        C, s, g, n_l, n_kl, n_vl, n_lw, m_vg, m_g, u_g = carry
        k, c_old, g_old = i[t], C[t], g[t]
        idx, cnt, s_t = index[t], count[t], s[t]
        b_t = cnt - s_t                                   # [J] t's background tokens
        old = jax.nn.one_hot(c_old, L, dtype=jnp.float32)
        old_g = jax.nn.one_hot(g_old, G, dtype=jnp.float32)
        n_l, n_lw = n_l - old, n_lw - jnp.sum(s_t) * old
        m_g, u_g = m_g - jnp.sum(b_t) * old_g, u_g - old_g
        rows = jnp.stack([jax.lax.dynamic_index_in_dim(n_vl, idx[j], keepdims=False)
                          for j in range(J)]) - s_t[:, None] * old          # [J, L]
        bg_rows = m_vg[idx] - b_t[:, None] * old_g                           # [J, G]
        logits = log_concept_predictive(hyper, n_l, n_kl[k] - old, rows, n_lw, s_t,
                                        jnp.sum(s_t), V, word_power)
        c_new = jnp.argmax(logits + gumbel_C[t]).astype(C.dtype)
        new = jax.nn.one_hot(c_new, L, dtype=jnp.float32)
        if G > 1:  # g_t given the switches: the concept step's twin on the background tokens
            B = jnp.maximum(bg_rows, 0.0) + hyper.beta_bg
            M = jnp.maximum(m_g, 0.0) + V * hyper.beta_bg
            logits_g = (jnp.log(jnp.maximum(u_g, 0.0) + hyper.eta / G)
                        + jnp.sum(lgamma_positive(B + b_t[:, None]) - lgamma_positive(B), axis=0)
                        + lgamma_positive(M) - lgamma_positive(M + jnp.sum(b_t)))
            g_new = jnp.argmax(logits_g + gumbel_g[t]).astype(g.dtype)
        else:
            g_new = g_old
        new_g = jax.nn.one_hot(g_new, G, dtype=jnp.float32)
        own = rows @ new                              # [J] concept counts of c_new, without t
        background = bg_rows @ new_g                  # [J] g_new's background counts, without t
        n_c = n_lw @ new                              # concept tokens of c_new, without t
        S1 = jnp.sum(n_lw)                            # concept tokens of every datum but t
        S0 = jnp.sum(m_g)                             # background tokens of every datum but t
        m_c = m_g @ new_g                             # g_new's background tokens, without t

        def _switch(totals, word):  # one word's split, given the splits drawn before it
            n_c, S1, S0, m_c = totals
            c, own_j, background_j, gumbel = word
            rest = jnp.maximum(c - outcomes, 0.0)
            lp = (log_binomial[c.astype(jnp.int32)]
                  + _rising(hyper.lambda_a + S1, outcomes) + _rising(hyper.lambda_b + S0, rest)
                  + _rising(own_j + hyper.beta0, outcomes) - _rising(n_c + V * hyper.beta0,
                                                                     outcomes)
                  + _rising(background_j + hyper.beta_bg, rest)
                  - _rising(m_c + V * hyper.beta_bg, rest))
            o = jnp.argmax(lp + gumbel).astype(jnp.float32)
            return (n_c + o, S1 + o, S0 + c - o, m_c + c - o), o

        # a rolled loop over the J words: unrolled, each copy of the log-gammas is seconds of
        # compiling, and the loop's overhead is small beside a step over many chains
        _, drawn = jax.lax.scan(_switch, (n_c, S1, S0, m_c),
                                (cnt, own, background, gumbel_s[t]))
        s_new = drawn.astype(s.dtype)
        b_new = cnt - s_new
        rows = rows + s_new[:, None] * new
        for j in range(J):
            n_vl = jax.lax.dynamic_update_index_in_dim(n_vl, rows[j], idx[j], 0)
        m_vg = m_vg.at[idx].set(bg_rows + b_new[:, None] * new_g)
        n_kl = n_kl.at[k, c_old].add(-1.0).at[k, c_new].add(1.0)
        return (C.at[t].set(c_new), s.at[t].set(s_new), g.at[t].set(g_new), n_l + new, n_kl,
                n_vl, n_lw + jnp.sum(s_new) * new, m_vg, m_g + jnp.sum(b_new) * new_g,
                u_g + new_g), None

    start = (C, s, g, oc.sum(0), jax.nn.one_hot(i, K, dtype=jnp.float32).T @ oc, n_vl,
             n_vl.sum(axis=0), m_vg, m_vg.sum(axis=0), og.sum(0))
    C, s, g = jax.lax.scan(_step, start, jnp.arange(N))[0][:3]
    return C, s, g


def log_switch_evidence(O, concept, hyper: Hyper, word_mask, g=None, templates: int = 1,
                        beta_bg_grid=None, max_count: int = 0):
    """log p(background words, switches, g | h) with ψ, ρ and λ integrated out, the binomial
    coefficients of the (utterance, word) splits included: what the switch model adds to the
    collapsed joint (the concept words' Dirichlet–multinomials are the usual term). ``g`` [N]:
    the utterances' templates (None: one background). With ``beta_bg_grid`` the background's
    term is averaged over β_bg's grid (counts of at most ``max_count``)."""
    if word_mask is None:
        word_mask = jnp.ones(O.shape[1], bool)
    g = jnp.zeros(O.shape[0], jnp.int32) if g is None else g
    background = O - concept
    m_gv = jnp.where(word_mask, background_table(O, concept, g, templates), 0.0)   # [G, V]
    V = jnp.sum(word_mask)
    S1, S0 = jnp.sum(concept), jnp.sum(background)
    a, b = hyper.lambda_a, hyper.lambda_b
    beta_bernoulli = (gammaln(a + S1) + gammaln(b + S0) - gammaln(a + b + S1 + S0)
                      + gammaln(a + b) - gammaln(a) - gammaln(b))
    dirmult = jnp.sum(gammaln(V * hyper.beta_bg) - gammaln(V * hyper.beta_bg + jnp.sum(m_gv, -1))
                      + jnp.sum(jnp.where(word_mask, gammaln(m_gv + hyper.beta_bg)
                                          - gammaln(hyper.beta_bg), 0.0), -1))
    if beta_bg_grid is not None:
        dirmult = log_mean_on_grid(background_grid_evidence(m_gv, word_mask, beta_bg_grid,
                                                            max_count))
    splits = jnp.sum(gammaln(O + 1.0) - gammaln(concept + 1.0) - gammaln(background + 1.0))
    if templates > 1:  # the templates' proportions ρ ~ Dir(η/G), integrated out
        u_g = jnp.sum(jax.nn.one_hot(g, templates, dtype=jnp.float32), 0)
        dirmult = dirmult + log_dirichlet_multinomial(u_g, hyper.eta / templates)
    return beta_bernoulli + dirmult + splits


def sample_background(key, O, concept, hyper: Hyper, word_mask, g=None, templates: int = 1):
    """(log W_0 [V], log λ) ~ their conditionals given the switches (and templates g): each
    ψ_g ~ Dir(β_bg + m_g·), ρ ~ Dir(η/G + u), W_0 = Σ_g ρ_g ψ_g (one ψ, W_0 itself, with one
    background), and λ ~ Beta(a + S_1, b + S_0) as a ratio of two gamma variates."""
    g = jnp.zeros(O.shape[0], jnp.int32) if g is None else g
    background = jnp.where(word_mask, background_table(O, concept, g, templates), 0.0)
    u_g = jnp.sum(jax.nn.one_hot(g, templates, dtype=jnp.float32), 0)
    return background_given_counts(key, background, u_g, jnp.sum(concept), hyper, word_mask)


def background_given_counts(key, m_gv, u_g, concept_tokens, hyper: Hyper, word_mask=True):
    """:func:`sample_background` from the counts: background tokens per (template, word)
    ``m_gv`` [G, V], events per template ``u_g`` [G] and the concept tokens in all."""
    templates, V = m_gv.shape
    shapes = jnp.concatenate([(hyper.beta_bg + m_gv).reshape(-1)]
                             + ([hyper.eta / templates + u_g] if templates > 1 else [])
                             + [jnp.stack([hyper.lambda_a + concept_tokens,
                                           hyper.lambda_b + jnp.sum(m_gv)])])
    gam = log_gamma(key, shapes)
    log_psi = jnp.where(word_mask, gam[:templates * V].reshape(templates, V), -jnp.inf)
    log_psi = log_psi - jax.scipy.special.logsumexp(log_psi, axis=-1, keepdims=True)
    if templates > 1:
        log_rho = gam[templates * V:templates * (V + 1)]
        log_psi = log_psi + (log_rho - jax.scipy.special.logsumexp(log_rho))[:, None]
    log_W0 = jnp.where(word_mask, jax.scipy.special.logsumexp(log_psi, axis=0), ABSENT_LOG_W)
    log_lambda = gam[-2] - jnp.logaddexp(gam[-2], gam[-1])
    return log_W0, log_lambda
