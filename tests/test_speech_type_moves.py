"""Type-based split/merge moves: the Hastings ratio is the proposal's, the chain of blocked and
type moves samples the exact posterior of a tiny corpus, the seating stays consistent."""

import copy
import itertools
import math
from collections import Counter

import numpy as np
import pytest
from scipy import stats

from spcoa_jax.speech.candidates import candidates, word_scores
from spcoa_jax.speech.lattice import Arc, chain, from_arcs
from spcoa_jax.speech.npylm import EOS_BASE, WordModel
from spcoa_jax.speech.segment import sample_words
from spcoa_jax.speech.syllables import kana_to_syllables
from spcoa_jax.speech.type_moves import TypeMoves

KA, KI, KO, KU = (kana_to_syllables(c)[0] for c in "かきこく")
# no syllable twice in an utterance: its bigrams then have distinct contexts, and with the unigram
# and spelling levels frozen the blocked draw is the exact conditional (see _frozen_model)
CORPUS = [(KA, KI), (KA, KI, KO, KU), (KI, KO), (KU, KA, KI)]
MAX_WORD = 3
"""Shorter than the longest utterance: where two adjacent words are too long to merge, a state's
number of sites, hence the Hastings ratio, varies."""
FROZEN = 1e12
"""Strength that freezes a level at its base: c / (theta p0) ~ 1e-5 even for p0 ~ 116^-3."""


def _segmentations(syl):
    """Every segmentation of a syllable string into words of at most MAX_WORD syllables."""
    n = len(syl)
    for cuts in itertools.product((0, 1), repeat=n - 1):
        bounds = [0] + [k + 1 for k, c in enumerate(cuts) if c] + [n]
        if max(b - a for a, b in zip(bounds, bounds[1:])) <= MAX_WORD:
            yield tuple(tuple(syl[a:b]) for a, b in zip(bounds, bounds[1:]))


def _frozen_model(types, d, theta):
    """The word bigram stays a live Pitman-Yor level (d, theta); the unigram and the spelling
    model sit at their bases (p1 = p0, every syllable and the end of a word 0.3), so the exact
    posterior is a product of one-level restaurants that ``_py_marginal`` computes by enumerating
    seatings. (0.3 is no distribution over all strings; on this finite state space any positive
    weight defines a target, and 1/117 would put ~all the mass on the fewest words.)"""
    model = WordModel(types)
    model._uniform = 0.3
    model.word2.d, model.word2.theta = d, theta
    for level in (model.word1, model.bigram, model.unigram):
        level.theta = FROZEN
    return model


def _py_marginal(dishes, d, theta, p0):
    """Probability of a restaurant's customers' dishes (in this order; exchangeable), summed over
    every seating."""
    def rec(i, tables, c, t):
        if i == len(dishes):
            return 1.0
        w = dishes[i]
        sizes = tables.get(w, ())
        total = 0.0
        for k, n in enumerate(sizes):
            grown = dict(tables)
            grown[w] = sizes[:k] + (n + 1,) + sizes[k + 1:]
            total += (n - d) / (theta + c) * rec(i + 1, grown, c + 1, t)
        grown = dict(tables)
        grown[w] = sizes + (1,)
        return total + (theta + d * t) * p0[w] / (theta + c) * rec(i + 1, grown, c + 1, t + 1)
    return rec(0, {}, 0, 0)


def _exact_posterior(p0, d, theta, acoustic=lambda u, seg: 1.0):
    """{joint segmentation: probability} of CORPUS under the frozen model, each utterance's
    segmentation weighted by ``acoustic``."""
    out = {}
    for joint in itertools.product(*(list(_segmentations(u)) for u in CORPUS)):
        by_context: dict = {}
        for words in joint:
            for v, w in zip(["BOS", *words], [*words, "EOS"]):
                by_context.setdefault(v, []).append(w)
        out[joint] = (math.prod(_py_marginal(ds, d, theta, p0) for ds in by_context.values())
                      * math.prod(acoustic(u, seg) for u, seg in enumerate(joint)))
    z = sum(out.values())
    return {k: v / z for k, v in out.items()}


def _aligned(syl, rng):
    """A lattice of one string whose every inner boundary sits at two nodes (two alignments), each
    arc with its own score: a word has several paths between two nodes, and a boundary two
    nodes to lie at."""
    n = len(syl)
    at = lambda i: [0] if i == 0 else [2 * n - 1] if i == n else [2 * i - 1, 2 * i]
    arcs = [Arc(a, b, (syl[i],), float(rng.normal()))
            for i in range(n) for a in at(i) for b in at(i + 1)]
    return from_arcs(arcs, {2 * n - 1: 0.0}, 0)


def _setup(d=0.8, theta=0.3, lattices=None):
    lattices = [chain(list(u)) for u in CORPUS] if lattices is None else lattices
    cands, types = candidates(lattices, max_word=MAX_WORD, beam=50.0)
    model = _frozen_model(types, d, theta)
    spelled = {tuple(t[t >= 0].tolist()): k for k, t in enumerate(types)}
    p0 = {w: math.exp(model.log_p0(k)) for w, k in spelled.items()}
    p0["EOS"] = EOS_BASE
    return cands, types, model, p0


def _state(cands, types, current):
    return tuple(tuple(tuple(int(s) for s in types[c.wtype[k]] if s >= 0) for k in cur)
                 for c, cur in zip(cands, current))


def _all_states(cands, types):
    """Every joint state as candidate indices, and its syllable form."""
    per_utt = []
    for c in cands:
        lookup = {(int(c.start[k]), tuple(int(s) for s in types[c.wtype[k]] if s >= 0)): int(k)
                  for k in range(c.start.size - 1)}
        opts = []
        for seg in _segmentations(CORPUS[len(per_utt)]):
            pos, ids = 0, []
            for w in seg:
                ids.append(lookup[pos, w])
                pos += len(w)
            opts.append(ids)
        per_utt.append(opts)
    return [list(map(list, joint)) for joint in itertools.product(*per_utt)]


def test_hastings_ratio_is_the_proposal_probabilities_ratio():
    """For every state and every site: the proposal is reversible through the same kind of site,
    and log T(x|x') - log T(x'|x) equals what counting the sites of both states gives."""
    cands, types, model, _ = _setup()
    moves = TypeMoves(cands, types, max_word=MAX_WORD)
    states = _all_states(cands, types)

    def proposals(x):
        """{x': number of sites of x whose proposal is x'} and |Sigma(x)|."""
        site_counts = np.array([moves.sites(u, w) for u, w in enumerate(x)])
        out: Counter = Counter()
        for u in range(len(x)):
            for r in range(site_counts[u]):
                p = moves.propose(x, site_counts, u, r)
                if p is not None:
                    out[_state(cands, types, [p[0].get(v, x[v]) for v in range(len(x))])] += 1
        return out, int(site_counts.sum())

    table = {_state(cands, types, x): proposals(x) for x in states}
    checked, splits_and_merges, uneven = 0, Counter(), 0
    for x in states:
        site_counts = np.array([moves.sites(u, w) for u, w in enumerate(x)])
        key = _state(cands, types, x)
        for u in range(len(x)):
            for r in range(site_counts[u]):
                p = moves.propose(x, site_counts, u, r)
                if p is None:
                    continue
                new, log_h = p
                key2 = _state(cands, types, [new.get(v, x[v]) for v in range(len(x))])
                forward, total = table[key][0][key2], table[key][1]
                backward, total2 = table[key2][0][key], table[key2][1]
                assert backward > 0
                assert log_h == pytest.approx(math.log(backward / total2) - math.log(forward / total))
                splits_and_merges[sum(map(len, key2)) > sum(map(len, key))] += 1
                uneven += abs(log_h) > 0.05
                checked += 1
    assert checked > 100 and min(splits_and_merges.values()) > 30 and uneven > 30


def _sample_and_compare(cands, types, model, exact, scale=1.0):
    """Blocked draws and type moves at ``scale``; their states' frequencies against ``exact``."""
    moves = TypeMoves(cands, types, max_word=MAX_WORD)
    rng = np.random.default_rng(5)
    current = [[] for _ in cands]
    site_counts = np.zeros(len(cands), np.int64)
    sweeps, burn = 6000, 100
    drawn = []
    for sweep in range(sweeps + burn):
        # one utterance by a blocked draw, then type moves: most of the mixing is theirs
        for u in (rng.permutation(len(cands)) if sweep < 2 else [rng.integers(len(cands))]):
            _blocked_draw(rng, model, moves, cands, current, site_counts, u, scale)
        for _ in range(3):
            moves.step(rng, model, current, site_counts, scale)
        if sweep >= burn:
            drawn.append(_state(cands, types, current))
    keys = sorted(exact, key=exact.get, reverse=True)
    index = {k: i for i, k in enumerate(keys)}
    drawn = np.array([index[x] for x in drawn])
    p = np.array([exact[k] for k in keys])
    observed = np.bincount(drawn, minlength=p.size)
    # bins of under 10 expected draws pooled into one
    small = p * sweeps < 10
    p = np.append(p[~small], p[small].sum())
    observed = np.append(observed[~small], observed[small].sum())
    assert observed.sum() == sweeps and (~small).sum() >= 20  # a posterior spread over many states
    assert 0.2 < moves.accepted / moves.proposed < 0.9
    # the draws are correlated: the chi-square statistic is divided by the largest integrated
    # autocorrelation time of the likeliest states' indicators (about 2-3 here)
    tau = max(_autocorrelation_time(drawn == b) for b in range(8))
    assert 1.0 < tau < 6.0
    chi2 = ((observed - p * sweeps) ** 2 / (p * sweeps)).sum() / tau
    assert stats.chi2.sf(chi2, p.size - 1) > 1e-3


def test_blocked_and_type_moves_sample_the_exact_posterior():
    d, theta = 0.8, 0.3
    cands, types, model, p0 = _setup(d, theta)
    _sample_and_compare(cands, types, model, _exact_posterior(p0, d, theta))


def test_type_moves_weigh_the_paths_of_words_and_pieces():
    """Two alignments of every boundary: a word's paths are summed into one candidate, a split
    cuts at its best path's node, and the acoustic weights (at an annealing scale, path by path)
    enter the ratio; the posterior over segmentations sums over where the boundaries lie."""
    d, theta, scale = 0.8, 0.3, 0.5
    lattices = [_aligned(u, np.random.default_rng(3 + k)) for k, u in enumerate(CORPUS)]
    cands, types, model, p0 = _setup(d, theta, lattices)
    scores = [word_scores(c, scale) for c in cands]

    def acoustic(u, seg):
        """Sum over the candidate sequences spelling ``seg`` (every choice of boundary nodes)."""
        c, final = cands[u], cands[u].viterbi.size - 1
        def rec(node, i):
            if i == len(seg):
                return 1.0 if node == final else 0.0
            return sum(math.exp(scores[u][k]) * rec(int(c.end[k]), i + 1)
                       for k in range(c.offsets[-2]) if c.start[k] == node
                       and tuple(int(x) for x in types[c.wtype[k]] if x >= 0) == seg[i])
        return rec(0, 0)

    assert any(c.member_of is not None for c in cands)  # some words have several paths
    _sample_and_compare(cands, types, model, _exact_posterior(p0, d, theta, acoustic), scale)


def _blocked_draw(rng, model, moves, cands, current, site_counts, u, scale=1.0):
    """Utterance u's blocked draw: its words out, a path and segmentation drawn, back in."""
    c = cands[u]
    if current[u]:
        model.remove(rng, c.wtype[current[u]].tolist())
    current[u] = sample_words(rng, model, c, beta=scale)
    model.add(rng, c.wtype[current[u]].tolist())
    site_counts[u] = moves.sites(u, current[u])


def _autocorrelation_time(x, lags=40):
    x = x - x.mean()
    rho = np.array([(x[:-k] * x[k:]).mean() for k in range(1, lags)]) / (x * x).mean()
    return 1.0 + 2.0 * rho[rho > 0].sum()


def test_seating_stays_consistent_and_a_rejection_restores_it():
    words = [kana_to_syllables(w) for w in ("ここ", "は", "げんかん", "です", "だいどころ", "だよ")]
    sentences = [[0, 1, 2, 3], [0, 1, 4, 5], [2, 3], [0, 1, 2, 5], [4, 3], [0, 1, 4, 3]]
    corpus = [[s for k in sent for s in words[k]] for sent in sentences] * 2
    cands, types = candidates([chain(u) for u in corpus], max_word=6, beam=50.0)
    model = WordModel(types)
    moves = TypeMoves(cands, types, max_word=6)
    rng = np.random.default_rng(7)
    current = [[] for _ in cands]
    site_counts = np.zeros(len(cands), np.int64)
    for sweep in range(12):
        for u in rng.permutation(len(cands)):
            _blocked_draw(rng, model, moves, cands, current, site_counts, u)
        for _ in range(10):
            before = copy.deepcopy([level.tables for level in model._levels()])
            if not moves.step(rng, model, current, site_counts):
                assert [level.tables for level in model._levels()] == before
            for level in model._levels():
                level.check()
            for w in range(model.W + 1):
                assert model.word1.customers(w) == model.word2.tables_of(w)
            assert model.unigram.c_total.sum() == model.bigram.t_total.sum()
            # the bigram customers are exactly the bigrams of the current words
            seated = Counter((v, w) for u, cur in enumerate(current)
                             for ws in [cands[u].wtype[cur].tolist()]
                             for v, w in zip([model.W, *ws], [*ws, model.W]))
            assert seated == Counter({(h, w): sum(s) for h, ds in model.word2.tables.items() for w, s in ds.items()})
            assert list(site_counts) == [moves.sites(u, cur) for u, cur in enumerate(current)]
            for u, cur in enumerate(current):  # each utterance is still a path of its lattice
                c = cands[u]
                assert c.start[cur[0]] == 0 and all(c.end[a] == c.start[b] for a, b in zip(cur, cur[1:]))
                assert c.end[cur[-1]] == c.viterbi.size - 1
        model.resample(rng)
    assert moves.accepted > 5 and moves.proposed - moves.accepted > 5


def test_sequential_weight_is_an_unbiased_estimate_of_the_marginal():
    """exp of what ``add`` returns, over its random seatings, averages to the exact probability of
    the words summed over every seating (what makes the MH ratio the joint's, not a plug-in's)."""
    d, theta = 0.8, 0.3
    cands, types, _, p0 = _setup(d, theta)
    spelled = {tuple(t[t >= 0].tolist()): k for k, t in enumerate(types)}
    joint = tuple(tuple((s,) for s in u) for u in CORPUS)  # syllables as words: contexts shared
    by_context: dict = {}
    for words in joint:
        for v, w in zip(["BOS", *words], [*words, "EOS"]):
            by_context.setdefault(v, []).append(w)
    exact = math.prod(_py_marginal(ds, d, theta, p0) for ds in by_context.values())
    rng = np.random.default_rng(11)
    weights = []
    for _ in range(3000):
        model = _frozen_model(types, d, theta)
        weights.append(math.exp(sum(model.add(rng, [spelled[w] for w in words], score=True) for words in joint)))
    weights = np.array(weights)
    se = weights.std() / math.sqrt(weights.size)
    assert weights.std() > 0.01 * weights.mean()  # the seating matters: not a constant
    assert abs(weights.mean() - exact) < 4 * se
