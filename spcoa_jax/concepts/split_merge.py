"""Split–merge moves of whole concepts: a Metropolis–Hastings step on C given i, the concept
words and h (Θ integrated out), beside the collapsed sweep's one-datum-at-a-time moves.

A Gibbs sweep moves one utterance at a time, so two places merged into one concept (or one
place split over two) stay that way for hundreds of sweeps: each single move passes through a
state of lower probability. Chains then settle in different modes (split-R̂ of the log joint 2–3
on real buildings). This move proposes the whole change at once, as the sequentially allocated
split–merge sampler of Dahl (2003; Jain & Neal 2004 without the intermediate scans):

* pick an ordered pair of data (t1, t2) uniformly;
* same concept c: **split** it, t2 opening an empty concept c' (uniform among the E empty
  ones), every other datum of c allocated to c or c' in a random order, each from the two
  concepts' collapsed predictive given the data allocated before it;
* different concepts: **merge** C_{t2}'s concept into C_{t1}'s.

The proposal's probability q is the product of the allocation probabilities (for a merge, those
of re-creating the present split), so the acceptance ratio is exact:

    split: p(C') / p(C) · E / q(C'),      merge: p(C') / p(C) · q(C) / (E + 1).

Only the factors of the collapsed joint that C touches enter p: π's, the φ_l's and the W_l's
Dirichlet–multinomials (:func:`log_concept_joint`); the positions' evidence depends on i alone.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from kernels.samplers import gumbel_of, uniforms
from spcoa_jax.concepts.hyper import Hyper, concept_terms, log_concept_predictive


def log_concept_joint(C, i, index, count, V_table: int, hyper: Hyper, word_mask=None,
                      word_power=1.0):
    """log p(C, i, concept words | h) up to what C does not touch: DirMult(n_l | γ/L) +
    Σ_l DirMult(n_lk | α/K) + word_power · Σ_l DirMult(n_lv | β0), from the sparse rows
    (index, count) [N, J] of the concept-word table (``V_table`` columns)."""
    oc = jax.nn.one_hot(C, hyper.L, dtype=jnp.float32)
    n_lv = jnp.zeros((hyper.L, V_table), jnp.float32).at[C[:, None], index].add(count)
    t = concept_terms(oc.sum(0), oc.T @ jax.nn.one_hot(i, hyper.K), n_lv, hyper, word_mask)
    return t["gamma"] + t["alpha"] + word_power * t["beta0"]


def _allocate(key, i, index, count, V_table: int, V, hyper: Hyper, members, anchors, given,
              forced, word_power):
    """Sequential allocation of ``members`` [N] (bool, anchors excluded) to groups 0 / 1, the
    anchors (t1, t2) seeding them. Drawn from the groups' collapsed predictives, or, where
    ``forced``, set to ``given`` [N]; returns (group [N], log q of the allocation)."""
    K = hyper.K
    N, J = index.shape
    u = uniforms(key, (N, 3))          # one sampler call: the order and the N draws
    order = jnp.argsort(u[:, 0])
    gumbel = gumbel_of(u[:, 1:])
    t1, t2 = anchors
    tokens = jnp.sum(count, axis=1)
    seeds = jnp.stack([t1, t2])
    g = jnp.zeros(N, jnp.int32).at[t2].set(1)
    n = jnp.ones(2)
    n_k = jnp.zeros((2, K)).at[jnp.arange(2), i[seeds]].add(1.0)
    n_v = jnp.zeros((V_table, 2)).at[index[seeds].T, jnp.arange(2)].add(count[seeds].T)
    n_w = tokens[seeds]

    def _step(carry, t):
        g, n, n_k, n_v, n_w, log_q = carry
        rows = jnp.stack([jax.lax.dynamic_index_in_dim(n_v, index[t, j], keepdims=False)
                          for j in range(J)])                                # [J, 2]
        cnt = count[t][:, None]
        logits = log_concept_predictive(hyper, n, n_k[:, i[t]], rows, n_w, count[t], tokens[t],
                                        V, word_power)
        log_p = logits - jax.nn.logsumexp(logits)
        pick = jnp.where(forced, given[t], jnp.argmax(logits + gumbel[t])).astype(jnp.int32)
        on = members[t]
        add = jnp.where(on, jax.nn.one_hot(pick, 2), 0.0)
        rows = rows + cnt * add
        for j in range(J):
            n_v = jax.lax.dynamic_update_index_in_dim(n_v, rows[j], index[t, j], 0)
        return (g.at[t].set(jnp.where(on, pick, g[t])), n + add,
                n_k.at[:, i[t]].add(add), n_v, n_w + tokens[t] * add,
                log_q + jnp.where(on, log_p[pick], 0.0)), None

    start = (g, n, n_k, n_v, n_w, jnp.float32(0.0))
    g, *_, log_q = jax.lax.scan(_step, start, order)[0]
    return g, log_q


def split_merge(key, C, i, index, count, V_table: int, V, hyper: Hyper, word_mask=None,
                word_power=1.0):
    """One split–merge proposal and its accept/reject (module docstring): returns (C, accepted).
    ``index``, ``count`` [N, J]: the sparse rows of the concept words; ``V``: the vocabulary
    size (``V_table`` columns, the rest padding)."""
    L = hyper.L
    N = C.shape[0]
    k_draw, k_alloc = jax.random.split(key)
    u = uniforms(k_draw, (3 + L,))     # the pair, the acceptance, the empty concept's Gumbels
    t1 = jnp.minimum((u[0] * N).astype(jnp.int32), N - 1)
    t2 = jnp.minimum((u[1] * (N - 1)).astype(jnp.int32), N - 2)
    t2 = t2 + (t2 >= t1)
    c1, c2_now = C[t1], C[t2]
    split = c1 == c2_now
    empty = ~jnp.any(jax.nn.one_hot(C, L, dtype=jnp.bool_), axis=0)
    E = jnp.sum(empty)
    fresh = jnp.argmax(jnp.where(empty, gumbel_of(u[3:]), -jnp.inf))
    c2 = jnp.where(split, fresh, c2_now)
    members = ((C == c1) | (C == c2_now)) & (jnp.arange(N) != t1) & (jnp.arange(N) != t2)
    g, log_q = _allocate(k_alloc, i, index, count, V_table, V, hyper, members, (t1, t2),
                         (C == c2_now).astype(jnp.int32), ~split, word_power)
    in_pair = members | (jnp.arange(N) == t1) | (jnp.arange(N) == t2)
    proposed = jnp.where(split, jnp.where(in_pair, jnp.where(g == 1, c2, c1), C),
                         jnp.where(in_pair, c1, C)).astype(C.dtype)
    log_ratio = (log_concept_joint(proposed, i, index, count, V_table, hyper, word_mask,
                                   word_power)
                 - log_concept_joint(C, i, index, count, V_table, hyper, word_mask, word_power)
                 + jnp.where(split, jnp.log(E.astype(jnp.float32)) - log_q,
                             log_q - jnp.log(E + 1.0)))
    accept = (jnp.log(u[2]) < log_ratio) & ~(split & (E == 0))
    return jnp.where(accept, proposed, C), accept
