"""The online learner against exact answers: its joint against the batch sampler's collapsed
joint, its conditional against the ratio of joints, the particles after the last event against
the enumerated posterior, and one particle without rejuvenation as sequential draws from the
exact conditional (resampling itself: test_resampling.py)."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats
from scipy.special import gammaln

from spcoa_jax.concepts import online
from spcoa_jax.concepts.hyper import Hyper, log_joint_collapsed
from spcoa_jax.concepts.switch import log_switch_evidence
from spcoa_jax.errors import SpcoaError

from enumeration import canonical

TINY = Hyper(L=2, K=2, alpha=1.0, gamma=1.0, beta0=0.7, m0=(0.0, 0.0), kappa0=1.0,
             V0=((0.5, 0.0), (0.0, 0.5)), nu0=3.0, beta_bg=0.6, lambda_a=1.5, lambda_b=1.0, G=2,
             eta=1.0)
FIXED = (None, None, None)   # no hyper-priors: TINY's values
X = np.array([[0.0, 0.1], [0.2, -0.1], [1.2, 1.0], [0.9, 1.3]], np.float32)
O = np.array([[1.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 1.0, 1.0]], np.float32)


# each event's position as a cloud of two poses, unequally weighted (position uncertainty)
CLOUD = (X[:, None, :] + np.array([[0.0, 0.0], [0.6, -0.4]], np.float32),
         np.array([[0.7, 0.3], [0.5, 0.5], [0.2, 0.8], [0.6, 0.4]]))


def _stats(ev, V, hyper, C, i, g, s, m=None):
    """The counts of events with indices C, i, g, switches s [N, T] and poses m (default: the
    first) (C = −1: unheard)."""
    p = online.empty_particles(jax.random.key(0), 1, ev, V, hyper, FIXED)
    st = jax.tree.map(lambda a: a[0], p.stats)
    m = jnp.zeros(len(C), jnp.int32) if m is None else m
    for t in range(len(C)):
        st = online._add(st, ev.event(t), C[t], i[t], g[t],
                         jnp.asarray(s[t], jnp.float32), m[t], 1.0)
    return st


def _random_state(rng, ev, hyper, N):
    T = ev.tokens.shape[1]
    return (rng.integers(0, hyper.L, N), rng.integers(0, hyper.K, N),
            rng.integers(0, hyper.G, N), rng.integers(0, 2, (N, T)) * np.asarray(ev.mask[:N]))


def test_joint_is_the_batch_template_models_joint():
    """For any indices and switches, the online joint of the ordered tokens plus the log
    binomial coefficients of the (utterance, word) splits is the batch sampler's collapsed
    joint (log_joint_collapsed on the concept tokens + log_switch_evidence), up to one
    constant."""
    ev, V = online.events(X, O), O.shape[1]
    rng = np.random.default_rng(0)
    gaps = []
    for _ in range(12):
        C, i, g, s = _random_state(rng, ev, TINY, len(X))
        concept = np.zeros_like(O)
        for t in range(len(X)):
            np.add.at(concept[t], np.asarray(ev.tokens[t]), s[t])
        mine = float(online.log_joint(_stats(ev, V, TINY, C, i, g, s), TINY, V, ev.centre))
        splits = np.sum(gammaln(O + 1) - gammaln(concept + 1) - gammaln(O - concept + 1))
        batch = float(log_joint_collapsed(jnp.asarray(X), jnp.asarray(concept), jnp.asarray(C),
                                          jnp.asarray(i), TINY)
                      + log_switch_evidence(jnp.asarray(O), jnp.asarray(concept), TINY, None,
                                            jnp.asarray(g), TINY.G))
        gaps.append(batch - mine - splits)
    assert np.ptp(gaps) < 1e-3


SYLLABLES = [[3, 5], [3], [5, 5, 7], [3, 7]]  # features of the 4 events (a repeat in one)


@pytest.mark.parametrize("syllables,clouds", [(None, None), (SYLLABLES, None), (None, CLOUD)])
def test_conditional_is_the_ratio_of_joints(syllables, clouds):
    """log_conditional's joint over (C, g, pattern) plus its pose-and-spot term is, for every
    value of event t's indices, the joint with t at that value minus the joint without t (one
    constant over the values)."""
    ev, V = online.events(X, O, syllables, clouds), O.shape[1]
    rng = np.random.default_rng(1)
    C, i, g, s = _random_state(rng, ev, TINY, 3)
    C, i, g = (np.append(a, online.UNSEEN) for a in (C, i, g))
    s = np.vstack([s, np.zeros((1, s.shape[1]))])
    M = ev.x.shape[1]
    m = np.append(rng.integers(0, M, 3), 0)
    rest = _stats(ev, V, TINY, C, i, g, s, m)
    pats = online.word_patterns(ev.tokens.shape[1], "templates")
    cond = online.log_conditional(rest, ev, 3, TINY, V, pats)
    joint, spots = cond.joint, cond.spots
    assert float(cond.log_predictive) == pytest.approx(
        float(jax.nn.logsumexp(joint[jnp.isfinite(joint)])), abs=1e-4)
    base = float(online.log_joint(rest, TINY, V, ev.centre))
    gaps = []
    for l, k, gg, p, mm in itertools.product(range(TINY.L), range(TINY.K), range(TINY.G),
                                             range(pats.shape[0]), range(M)):
        if not np.isfinite(joint[l, gg, p]):
            assert np.any(np.asarray(pats[p]) * (1 - np.asarray(ev.mask[3])))
            continue
        full = online._add(rest, ev.event(3), l, k, gg, pats[p], mm, 1.0)
        gaps.append(float(online.log_joint(full, TINY, V, ev.centre)) - base
                    - float(joint[l, gg, p] + spots[mm, k, l]))
    assert len(gaps) == TINY.L * TINY.K * TINY.G * 4 * M and np.ptp(gaps) < 1e-3


# the enumerable problems: 3 events of one token each
X3 = X[:3]
O3 = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]], np.float32)


def _cloud3(clouds):
    return None if clouds is None else (clouds[0][:3], clouds[1][:3])


def _posterior(hyper, words, beta0_grid=None, syllables=None, clouds=None):
    """{(C, i, g canonical, switches, poses[, β0]): p} over every state of the 3 events (and
    every β0 of ``beta0_grid``, uniform a priori), the joints of all states in one vmapped
    call."""
    ev, V = online.events(X3, O3, syllables, _cloud3(clouds)), O3.shape[1]
    switch_values = [(1.0,)] if words == "all" else [(0.0,), (1.0,)]
    states = list(itertools.product(
        itertools.product(range(hyper.L), repeat=3), itertools.product(range(hyper.K), repeat=3),
        itertools.product(range(hyper.G), repeat=3), itertools.product(switch_values, repeat=3),
        itertools.product(range(ev.x.shape[1]), repeat=3), beta0_grid or (hyper.beta0,)))
    C, i, g, s, m, b = (jnp.asarray(np.array([st[j] for st in states])) for j in range(6))

    @jax.jit
    @jax.vmap
    def joint(C, i, g, s, m, b):
        st = _stats(ev, V, hyper, C, i, g, s, m)
        return online.log_joint(st, hyper._replace(beta0=b), V, ev.centre)

    lj = np.asarray(joint(C, i, g, s.astype(jnp.float32), m, b.astype(jnp.float32)), np.float64)
    exact = {}
    for state, v in zip(states, lj):
        key = _key(*state[:5]) + (() if beta0_grid is None else (state[5],))
        exact[key] = np.logaddexp(exact.get(key, -np.inf), v)
    total = np.logaddexp.reduce(list(exact.values()))
    return {k: float(np.exp(v - total)) for k, v in exact.items()}


def _key(C, i, g, s, m):
    return (canonical(C), canonical(i), canonical(g), tuple(float(v[0]) for v in s),
            tuple(int(v) for v in m))


def _chisquare(observed: dict, exact: dict, n: int) -> float:
    keys = sorted(exact, key=exact.get, reverse=True)
    expected = np.array([exact[k] for k in keys], np.float64)
    expected *= n / expected.sum()
    counts = np.array([observed.get(k, 0) for k in keys], float)
    assert counts.sum() == n
    big = expected >= 5  # chi-square needs expected counts >= 5: pool the rest into one bin
    assert big.sum() >= 4
    if not big.all():
        counts = np.append(counts[big], counts[~big].sum())
        expected = np.append(expected[big], expected[~big].sum())
    return stats.chisquare(counts, expected).pvalue


BETA0_GRID = (0.2, 2.0)


@pytest.mark.parametrize("words,hyper,grid,syllables,clouds", [
    ("templates", TINY._replace(K=1), None, None, None),  # concepts, templates and switches
    ("all", TINY._replace(G=1), None, None, None),    # concepts and positions, the paper's words
    ("all", TINY._replace(G=1, K=1), BETA0_GRID, None, None),  # and β0 on its hyper-prior
    ("templates", TINY._replace(K=1), None, [[2, 4], [4], [2, 2]], None),  # syllable features
    ("all", TINY._replace(G=1), None, None, CLOUD),   # positions as clouds of two poses
])
def test_particles_match_the_enumerated_posterior(words, hyper, grid, syllables, clouds):
    """With the lag covering every event and many sweeps, the particles after the last event
    are draws from the exact posterior (chi-square), β0 among them where it has a grid, the
    poses among them where positions are clouds; the posterior of other word priors is
    rejected, so the test has power."""
    R = 3000
    settings = online.OnlineSettings(particles=R, lag=3, sweeps=12, ess=1.01, words=words,
                                     grids=(grid, None, None))
    r = online.learn_online(jax.random.key(3), X3, O3, hyper, settings, syllables=syllables,
                            clouds=_cloud3(clouds))
    p = r.particles
    assert np.allclose(np.asarray(p.log_w), -np.log(R))      # resampled at every step
    observed = {}
    for C, i, g, s, m, h in zip(*(np.asarray(a) for a in (p.C, p.i, p.g, p.s, p.m, p.h))):
        key = _key(C, i, g, s, m) + (() if grid is None else
                                     (min(grid, key=lambda b: abs(b - h[0])),))
        observed[key] = observed.get(key, 0) + 1
    exact = _posterior(hyper, words, grid, syllables, clouds)
    assert set(observed) <= set(exact)
    assert _chisquare(observed, exact, R) > 1e-3
    if grid is None:
        other = _posterior(hyper._replace(beta0=3.0, beta_bg=3.0,
                                          V0=((2.0, 0.0), (0.0, 2.0))), words, None, syllables,
                           clouds)
    else:   # the exact posterior with the two values of β0 swapped
        other = {k[:-1] + (grid[1 - grid.index(k[-1])],): v for k, v in exact.items()}
    assert _chisquare(observed, other, R) < 1e-6
    if clouds is not None:  # the poses' weights count: the posterior with them swapped is not it
        swapped = _posterior(hyper, words, grid, syllables, (clouds[0], clouds[1][:, ::-1]))
        assert _chisquare(observed, swapped, R) < 1e-6


def test_one_particle_without_rejuvenation_draws_each_event_once():
    """R = 1, lag 0: a step never changes an earlier event, compiles once for every t, and the
    new event's indices are draws from the exact conditional (chi-square over keys)."""
    ev, V = online.events(X, O), O.shape[1]
    settings = online.OnlineSettings(particles=1, lag=0, sweeps=0, grids=FIXED)
    p = online.empty_particles(jax.random.key(0), 1, ev, V, TINY, FIXED)
    before, compiled = None, online.online_step._cache_size()
    for t in range(len(X)):
        p, _ = online.online_step(jax.random.key(t), p, ev, t, hyper=TINY, settings=settings, V=V)
        if before is not None:
            assert np.array_equal(np.asarray(p.C[0, :t]), before)
        before = np.asarray(p.C[0, :t + 1])
    assert online.online_step._cache_size() == compiled + 1   # one program for every t
    # event 3's draws from the particle's state after 3 events, over 4000 keys
    start = jax.tree.map(lambda a: a, p)
    start = start._replace(C=start.C.at[0, 3].set(online.UNSEEN))
    rest = online._add(jax.tree.map(lambda a: a[0], p.stats), ev.event(3), p.C[0, 3],
                       p.i[0, 3], p.g[0, 3], p.s[0, 3], p.m[0, 3], -1.0)
    start = start._replace(stats=jax.tree.map(lambda a: a[None], rest))
    keys = jax.random.split(jax.random.key(9), 4000)
    draws = jax.vmap(lambda k: online.online_step(k, start, ev, 3, hyper=TINY,
                                                  settings=settings, V=V)[0])(keys)
    pats = online.word_patterns(ev.tokens.shape[1], "templates")
    cond = online.log_conditional(rest, ev, 3, TINY, V, pats)
    joint, spots = cond.joint, cond.spots
    full = np.asarray(joint)[:, None] + np.asarray(spots)[0].T[:, :, None, None]  # [L, K, G, P]
    prob = np.exp(full - np.logaddexp.reduce(full[np.isfinite(full)]))
    pat_index = {tuple(np.asarray(q)): j for j, q in enumerate(pats)}
    observed = {}
    for l, k, g, s in zip(*(np.asarray(a)[:, 0, 3] for a in (draws.C, draws.i, draws.g,
                                                              draws.s))):
        key = (int(l), int(k), int(g), pat_index[tuple(s * np.asarray(ev.mask[3]))])
        observed[key] = observed.get(key, 0) + 1
    exact = {idx: float(v) for idx, v in np.ndenumerate(prob) if v > 0}
    assert _chisquare(observed, exact, len(keys)) > 1e-3


def test_widening_the_tables_changes_no_probability():
    """A stream's tables widened (more word columns, more token slots): the joint of the same
    indices and the next event's conditional are unchanged, and V (the words known), not the
    tables' width, is the Dirichlets' dimension."""
    ev, V = online.events(X, O), O.shape[1]
    C, i, g, s = _random_state(np.random.default_rng(1), ev, TINY, 3)
    rest = _stats(ev, V, TINY, C, i, g, s)
    T = ev.tokens.shape[1]
    p = online.empty_particles(jax.random.key(0), 1, ev, V, TINY, FIXED)
    p = p._replace(stats=jax.tree.map(lambda a: a[None], rest))
    wide, wide_ev = online.widened(p, ev, 7, T + 2)
    wide_rest = jax.tree.map(lambda a: a[0], wide.stats)
    assert wide_rest.n_vl.shape[0] == 7 and wide_ev.tokens.shape[1] == T + 2
    np.testing.assert_allclose(online.log_joint(wide_rest, TINY, V, ev.centre),
                               online.log_joint(rest, TINY, V, ev.centre), rtol=1e-6)
    narrow = online.log_conditional(rest, ev, 3, TINY, V, online.word_patterns(T, "templates"))
    broad = online.log_conditional(wide_rest, wide_ev, 3, TINY, V,
                                   online.word_patterns(T + 2, "templates"))
    np.testing.assert_allclose(broad.log_predictive, narrow.log_predictive, rtol=1e-5)
    assert float(online.log_joint(wide_rest, TINY, 7, ev.centre)) != pytest.approx(
        float(online.log_joint(rest, TINY, V, ev.centre)))


def test_bad_words_are_refused():
    with pytest.raises(SpcoaError, match="whole word counts"):
        online.events(X, O * 0.5)
    with pytest.raises(SpcoaError, match="at most 10"):
        online.events(X[:1], np.full((1, 3), 4.0))
    with pytest.raises(SpcoaError, match="expected one of templates, all"):
        online.word_patterns(2, "switch")


SENTENCES = ["ここ わ だいどころ", "だいどころ です", "ここ わ げんかん", "げんかん です",
             "だいどころ だ よ", "げんかん だ よ", "ここ が だいどころ", "ここ が げんかん"]


def _two_rooms(folder) -> list[str]:
    """Explicit files of 16 utterances in two rooms 8 m apart, taught alternately: the flags."""
    labels = [0, 0, 1, 1, 0, 1, 0, 1] * 2
    rng = np.random.default_rng(0)
    x = np.array([[0.0, 0.0], [6.0, 5.0]])[labels] + rng.normal(0, 0.2, (16, 2))
    (folder / "p.txt").write_text("".join(f"{a:.3f} {b:.3f}\n" for a, b in x))
    (folder / "s.txt").write_text("\n".join(SENTENCES * 2) + "\n", encoding="utf-8")
    (folder / "l.txt").write_text(",".join(map(str, labels)) + "\n")
    return ["--positions", str(folder / "p.txt"), "--sentences", str(folder / "s.txt"),
            "--labels", str(folder / "l.txt")]


def test_learn_online_command_recovers_two_places_and_plots(tmp_path, capsys):
    """``spcoa learn --online`` on explicit files of two rooms apart, taught alternately: the
    two concepts are found (ARI_C 1), the JSON has one entry a step and the names, ``spcoa plot``
    draws the run; words that are not known when heard, and a bad R, are refused."""
    import json

    from spcoa_jax.cli import main

    files = _two_rooms(tmp_path) + ["--names", str(tmp_path / "n.txt")]
    (tmp_path / "n.txt").write_text("daidokoro\ngeNkaN\n")
    out = tmp_path / "online"
    code = main(["learn", *files, "--online", "--seeds", "2", "--particles", "30", "--lag", "3",
                 "--rejuvenate", "2", "--out", str(out), "--json"])
    printed = capsys.readouterr().out.strip().splitlines()[-1]
    assert code == 0
    result = json.loads(printed)
    assert result["model"] == "online" and result["per_seed"]["ARI_C"] == [1.0, 1.0]
    steps = result["per_step"]
    assert len(steps["seconds"]) == len(steps["concepts"]) == len(steps["ARI_C"]) == 16
    assert steps["concepts"][-1] == 2 and steps["ARI_C"][-1] == 1.0
    assert sorted(n["romaji"] for n in result["names"].values()) == ["daidokoro", "geNkaN"]
    assert json.loads((out / "online.json").read_text())["per_step"] == steps
    assert main(["plot", str(out)]) == 0 and (out / "figures" / "online.png").is_file()
    capsys.readouterr()
    assert main(["learn", *files, "--online", "--words", "bos"]) == 2
    assert "not online" in capsys.readouterr().err
    assert main(["learn", *files, "--online", "--particles", "0"]) == 2
    assert "--particles >= 1" in capsys.readouterr().err


def test_learn_online_segments_lattices_as_it_goes(tmp_path, capsys):
    """``--online --words lattice``: the simulated recognizer's lattices of the two rooms'
    sentences segmented online; the spots are found (ARI_i 1), the words heard are scored
    (sentence PAR); segmenting all at once (nbest1) and a negative --segment-sweeps are
    refused."""
    import json

    from spcoa_jax.cli import main

    files = _two_rooms(tmp_path)
    assert main(["learn", *files, "--online", "--words", "lattice", "--seeds", "1",
                 "--particles", "30", "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["words"] == "lattice" and result["segment_sweeps"] == 10
    assert result["syllable_features"] is False  # online: off by default
    assert result["per_seed"]["ARI_i"] == [1.0]
    assert 0.6 < result["PAR_sentence"]["mean"] <= 1.0
    assert len(result["per_step"]["seconds"]) == 16
    assert main(["learn", *files, "--online", "--words", "nbest1"]) == 2
    assert "not online" in capsys.readouterr().err
    assert main(["learn", *files, "--online", "--words", "lattice", "--segment-sweeps",
                 "-1"]) == 2
    assert "--segment-sweeps >= 0" in capsys.readouterr().err


def test_particle_theta_draws_the_posterior_of_its_counts():
    """Θ drawn for concept-aided localization from a particle's counts: over 4,000 draws the
    means of W (words, then the syllable features), π, λ and μ are the Dirichlet, Beta and NIW
    posterior means of those counts, within 5 standard errors of the draws; the feature
    columns carry no background mass. The counts move every mean far beyond that tolerance
    from the prior's, so the check has power."""
    ev, V = online.events(X, O, SYLLABLES), O.shape[1]
    C, i, g = np.array([0, 0, 0, 1]), np.array([0, 0, 1, 1]), np.array([0, 1, 0, 1])
    s = np.array(ev.mask, np.float32)  # every token a concept word but the 3rd event's
    s[2] = 0.0
    st = _stats(ev, V, TINY, C, i, g, s)
    h = online.empty_particles(jax.random.key(0), 1, ev, V, TINY, FIXED).h[0]
    features = np.array([3, 5, 7])
    D = 4000
    draw = jax.jit(jax.vmap(lambda k: online.particle_theta(k, st, h, TINY, V, ev.centre,
                                                            features)))
    th = draw(jax.random.split(jax.random.key(1), D))
    n_vl, n_sl = np.asarray(st.n_vl)[:V].T, np.asarray(st.n_sl)[features].T
    n_s, n_l = np.asarray(st.n_sl).sum(0), np.asarray(st.n_l)
    b = TINY.beta0
    mu_n = np.stack([(TINY.kappa0 * np.zeros(2) + X[i == k].sum(0)) / (TINY.kappa0 + (i == k).sum())
                     for k in range(TINY.K)])
    checks = {   # draws, posterior mean, prior mean
        "W": (np.exp(th.log_W[:, :, :V]), (b + n_vl) / (V * b + n_vl.sum(1, keepdims=True)),
              np.full((TINY.L, V), 1 / V)),
        "F": (np.exp(th.log_W[:, :, V:]), (b + n_sl) / (online.SYLLABLES * b + n_s[:, None]),
              np.full((TINY.L, 3), 1 / online.SYLLABLES)),
        "pi": (np.exp(th.log_pi), (TINY.gamma / TINY.L + n_l) / (TINY.gamma + n_l.sum()),
               np.full(TINY.L, 1 / TINY.L)),
        "lambda": (np.exp(th.log_lambda), np.array(
            (TINY.lambda_a + st.S[0]) / (TINY.lambda_a + TINY.lambda_b + st.S.sum())),
            np.array(TINY.lambda_a / (TINY.lambda_a + TINY.lambda_b))),
        "mu": (np.asarray(th.mu), mu_n, np.zeros((TINY.K, 2))),
    }
    for name, (draws, mean, prior) in checks.items():
        se = np.asarray(draws).std(0) / np.sqrt(D)
        np.testing.assert_array_less(np.abs(np.asarray(draws).mean(0) - mean), 5 * se + 1e-7,
                                     err_msg=name)
        assert np.max(np.abs(mean - prior) / (se + 1e-7)) > 20, name
    assert np.all(np.asarray(th.log_W0)[:, V:] <= online.ABSENT_LOG_W)


def _clouded_rooms():
    """The two rooms' 16 events, each position a cloud of two equally weighted poses: the
    true one and one 8 m away in a random direction (a localizer torn between two places)."""
    labels = np.array([0, 0, 1, 1, 0, 1, 0, 1] * 2)
    rng = np.random.default_rng(0)
    truth = np.array([[0.0, 0.0], [6.0, 5.0]])[labels] + rng.normal(0, 0.2, (16, 2))
    angle = rng.uniform(0, 2 * np.pi, 16)
    far = truth + 8.0 * np.stack([np.cos(angle), np.sin(angle)], 1)
    return labels, np.stack([truth, far], 1).astype(np.float32)


def test_clouds_of_poses_recover_what_their_means_lose():
    """Position uncertainty: learning from each event's cloud finds both rooms and picks every
    event's true pose (m = 0), where the clouds' means (4 m off, at random) lose the rooms."""
    from spcoa_jax.experiments.teaching import ari_against

    labels, points = _clouded_rooms()
    O = np.zeros((16, 4), np.float32)
    O[np.arange(16), labels] = 1.0           # the room's name
    O[np.arange(16), 2 + np.arange(16) % 2] = 1.0  # and one of two phrase words
    settings = online.OnlineSettings(particles=30)
    mean = points.mean(1)
    clouded = online.learn_online(jax.random.key(0), mean, O, settings=settings,
                                  clouds=(points, None))
    assert ari_against(clouded.i, labels, 50) == 1.0 and np.all(clouded.m == 0)
    plain = online.learn_online(jax.random.key(0), mean, O, settings=settings)
    assert ari_against(plain.i, labels, 50) < 0.5


def test_learn_online_reads_clouds(tmp_path, capsys):
    """``spcoa learn --online --clouds F.npz``: the two rooms' events as clouds (their means as
    the positions) are learned as their true poses (ARI_i 1); clouds of another count, in
    centimetres, or without --online are refused, naming what was expected."""
    import json

    from spcoa_jax.cli import main

    files = _two_rooms(tmp_path)
    labels, points = _clouded_rooms()
    mean = points.mean(1)
    (tmp_path / "p.txt").write_text("".join(f"{a:.4f} {b:.4f}\n" for a, b in mean))
    np.savez(tmp_path / "c.npz", points=points, weights=np.full((16, 2), 0.5))
    args = ["learn", *files, "--online", "--seeds", "1", "--particles", "30"]
    assert main([*args, "--clouds", str(tmp_path / "c.npz"), "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["per_seed"]["ARI_i"] == [1.0] and result["clouds"]["poses"] == 2
    for name, bad, what in [("n.npz", points[:15], "expected clouds of shape [16 events"),
                            ("cm.npz", points * 100.0, "expected the poses in metres")]:
        np.savez(tmp_path / name, points=bad)
        assert main([*args, "--clouds", str(tmp_path / name)]) == 2
        err = capsys.readouterr().err
        assert name in err and what in err
    assert main(["learn", *files, "--clouds", str(tmp_path / "c.npz")]) == 2
    assert "add --online" in capsys.readouterr().err
