"""The ``spcoa localize`` pipeline: problems, padding, concept utterances and the summary."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spcoa_jax.localize.concept_mcl import known_word_counts, speech_evidence, utterances
from spcoa_jax.localize.mcl import MCLConfig, mcl, particles_at
from spcoa_jax.localize.problem import Problem, arrays_only, length_groups, pad, padded_steps, stack
from spcoa_jax.localize.run import localize_rows, summarize
from spcoa_jax.robot.grid import make_grid
from spcoa_jax.robot.motion import make_noise
from spcoa_jax.robot.sensor import beam_skip, likelihood_field, likelihood_field_params, make_sensor
from spcoa_jax.world.stream import Stream


def _problem(steps, seed):
    rng = np.random.default_rng(seed)
    occ = np.zeros((20, 30), np.float32)
    occ[0] = occ[-1] = occ[:, 0] = occ[:, -1] = 1
    sensor = make_sensor(8, np.pi, 2.0)
    u = jnp.asarray(np.column_stack([np.zeros(steps), np.full(steps, 0.02), np.zeros(steps)]), jnp.float32)
    z = jnp.asarray(rng.uniform(0.2, 2.0, (steps, 8)), jnp.float32)
    x = jnp.asarray(np.column_stack([0.3 + 0.02 * np.arange(1, steps + 1), np.full(steps, 0.5), np.zeros(steps)]), jnp.float32)
    grid = make_grid(occ, 0.05)
    return Problem(grid, sensor, likelihood_field(grid, sensor, likelihood_field_params()),
                   make_noise(0.01, 0.01, 0.01, 0.01),
                   Stream(u, z, x, jnp.array([0.3, 0.5, 0.0])), np.array([1, steps - 1]),
                   np.ones(steps, bool), ("a", "b"))


def test_padding_changes_nothing():
    """Padded steps (no motion, max-range scans) leave the particles and their weights as they were."""
    p = _problem(6, 0)
    padded = pad(p, 10)
    assert padded.stream.u.shape == (10, 3) and padded.valid.tolist() == [True] * 6 + [False] * 4
    model = p.model
    key = jax.random.key(0)
    a, _ = mcl(key, particles_at(p.stream.x0, 50), p.stream.u, p.stream.z, model, p.noise)
    b, _ = mcl(key, particles_at(p.stream.x0, 50), padded.stream.u, padded.stream.z, model, p.noise)
    np.testing.assert_allclose(np.asarray(b.log_w), np.asarray(a.log_w), atol=1e-5)


def test_stack_pads_to_the_longest_and_keeps_text_apart():
    batch = stack([_problem(6, 0), _problem(9, 1)])
    assert batch.stream.u.shape == (2, 9, 3)
    assert batch.valid.sum(axis=1).tolist() == [6, 9]
    assert batch.test_sentences == [("a", "b"), ("a", "b")]


def test_a_run_pads_to_a_length_of_its_own():
    assert [padded_steps(n) for n in (6, 17, 18, 19, 37, 5585, 5896)] == \
        [6, 18, 18, 20, 40, 5632, 6144]
    assert all(n <= padded_steps(n) <= n * 9 / 8 for n in range(1, 3000))
    groups = length_groups([_problem(n, n) for n in (37, 40, 19, 17)])
    assert [g.tolist() for g, _ in groups] == [[0, 1], [2], [3]]
    assert [b.stream.u.shape[1] for _, b in groups] == [40, 20, 18]


def test_a_run_gives_the_same_numbers_alone_and_in_a_batch():
    """Runs of several lengths (padded apart, in groups) and their smoothed errors: run k of a
    batch is bit for bit run k alone, wherever it sits."""
    problems = [_problem(n, n) for n in (37, 40, 19, 17)]
    keys = jax.vmap(lambda s: jax.random.fold_in(jax.random.key(0), s))(jnp.arange(4))
    static = dict(num_particles=64, config=MCLConfig(lag=4), global_start=False)
    together = localize_rows(keys, problems, **static)
    for k in (1, 2):
        alone = localize_rows(keys[k:k + 1], problems[k:k + 1], **static)
        n = problems[k].stream.u.shape[0]
        assert together.valid[k].sum() == alone.valid[0].sum() == n
        np.testing.assert_array_equal(together.err[k, :n], alone.err[0, :n])
        np.testing.assert_array_equal(together.smoothed[k, :n], alone.smoothed[0, :n])
    assert np.isfinite(together.err[together.valid]).all()


def test_summary_ignores_padding_and_averages_trials():
    err = np.array([[0.1, 0.2, 9.0], [0.4, 0.6, 0.8]])
    smoothed = err / 2
    valid = np.array([[True, True, False], [True, True, True]])
    out = summarize(err, smoothed, valid, np.array([[0], [2]]))
    assert np.isclose(out["mean_error_m"], (0.15 + 0.6) / 2)
    np.testing.assert_allclose(out["per_trial"]["EAR"], [1.0, 1 / 3])
    assert np.isclose(out["EAR"], (1.0 + 1 / 3) / 2)
    assert np.isclose(out["filtered_teaching_error_m"], (0.1 + 0.8) / 2)
    assert np.isclose(out["smoothed_teaching_error_m"], (0.05 + 0.4) / 2)
    assert np.isclose(out["smoothed_mean_error_m"], (0.075 + 0.3) / 2)
    assert np.isclose(out["smoothed_EAR"], 1.0)
    assert out["steps"] == 3 and out["trials"] == 2


def test_known_word_counts_match_kana_and_romaji_vocabularies():
    assert known_word_counts("ここ わ げんかん だ よ", ("げんかん", "ここ", "です")).tolist() == [1, 1, 0]
    assert known_word_counts("ここ わ げんかん だ よ", ("geNkaN", "koko")).tolist() == [1, 1]
    spoken = utterances(5, [1, 3], ["げんかん", "げんかん げんかん"], ("げんかん",), word_weights=[0.5])
    assert spoken.heard.tolist() == [False, True, False, True, False]
    assert np.asarray(spoken.O)[:, 0].tolist() == [0, 0.5, 0, 1.0, 0]


def test_localize_command_on_the_dataset_stream(sigverse_path, capsys):
    """The command's interface: one JSON line with the keys users script against."""
    import json

    from spcoa_jax.cli import main

    assert main(["localize", "--data", str(sigverse_path), "--particles", "50", "--seeds", "2",
                 "--lag", "5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("mean_error_m", "EAR", "filtered_teaching_error_m", "smoothed_teaching_error_m"):
        assert np.isfinite(out[key]) and len(out["per_trial"][key]) == 2
    assert out["steps"] == 6712 and 0.0 <= out["EAR"] <= 1.0

    # --seed-offset shifts the seeds, and the tuning knobs at the setting's own values change
    # nothing: trial 0 of seeds 1-2 is trial 1 of seeds 0-1
    assert main(["localize", "--data", str(sigverse_path), "--particles", "50", "--seeds", "2",
                 "--lag", "5", "--seed-offset", "1", "--scan-weight", "0.05", "--noise-scale", "1",
                 "--min-explained", "0.7", "--json"]) == 0
    shifted = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert shifted["seed_offset"] == 1 and shifted["min_explained"] == 0.7
    for key in ("mean_error_m", "EAR", "smoothed_teaching_error_m"):
        assert shifted["per_trial"][key][0] == out["per_trial"][key][1]


def test_tuned_replaces_one_setting_and_rejects_what_does_not_apply():
    from spcoa_jax.errors import SpcoaError
    from spcoa_jax.localize.problem import tuned

    p = _problem(6, 0)
    assert tuned(p) is p
    assert float(tuned(p, scan_weight=0.25).model.weight) == 0.25
    np.testing.assert_allclose(np.asarray(tuned(p, noise_scale=0.5).noise.alpha), 0.005)
    with pytest.raises(SpcoaError, match="skips no beams"):
        tuned(p, min_explained=0.5)
    skipping = p._replace(model=beam_skip(p.model, likelihood_field_params(), 0.1, 0.7, 1.0))
    skipped = tuned(skipping, min_explained=0.4).model
    assert float(skipped.near_log_p) == float(skipping.model.near_log_p)
    assert [float(skipped.min_explained), float(skipped.max_skipped)] == pytest.approx([0.4, 1.0])
    for bad in (dict(scan_weight=0.0), dict(noise_scale=-1.0)):
        with pytest.raises(SpcoaError, match="> 0"):
            tuned(p, **bad)
    with pytest.raises(SpcoaError, match=r"\[0, 1\]"):
        tuned(skipping, min_explained=1.5)


def _mirror_room():
    """A bare 2 m x 3 m room, symmetric under the half-turn (x, y, θ) -> (2 - x, 3 - y, θ + π),
    and a robot whose 0.3 m range sensor never reaches a wall: every scan reads max range, so
    the sensor model weighs every pose alike and only the place name can tell where it is."""
    from spcoa_jax.robot.motion import odometry_increments

    res, border = 0.05, 2
    occ = np.ones((60 + 2 * border, 40 + 2 * border), np.float32)
    occ[border:-border, border:-border] = 0
    grid = make_grid(occ, res, origin=(-border * res, -border * res, 0.0))
    sensor = make_sensor(8, 2 * np.pi, 0.3)
    # it stands still, as at a teaching place: its heading stays unknown, so a cloud that
    # moved would fan out
    steps = 10
    x0 = np.array([0.6, 0.8, np.pi / 2], np.float32)
    x_true = np.tile(x0, (steps, 1))
    u = odometry_increments(jnp.asarray(np.vstack([x0, x_true])))
    stream = Stream(u, jnp.full((steps, 8), 0.3), jnp.asarray(x_true), jnp.asarray(x0))
    return Problem(grid, sensor, likelihood_field(grid, sensor, likelihood_field_params()),
                   make_noise(0.01, 0.01, 0.01, 0.01),
                   stream, np.array([0]), np.ones(steps, bool), ("ここ わ げんかん だ よ",))


def _two_place_theta():
    """Θ of two concepts, each one position distribution: ``げんかん`` where the robot is,
    ``ごみばこ`` at the mirror image of that place."""
    from spcoa_jax.concepts.hyper import Theta

    W = np.array([[0.9, 0.01, 0.09], [0.01, 0.9, 0.09]], np.float32)
    return Theta(log_W=jnp.log(W), mu=jnp.array([[0.6, 0.8], [1.4, 2.2]]),
                 Sigma=jnp.broadcast_to(0.04 * jnp.eye(2), (2, 2, 2)),
                 log_phi=jnp.log(jnp.array([[1.0, 1e-30], [1e-30, 1.0]])),
                 log_pi=jnp.log(jnp.array([0.5, 0.5]))), ("げんかん", "ごみばこ", "だ")


def test_concepts_pick_the_mode_that_geometry_cannot():
    """Known answer: with a sensor that sees nothing, global MCL's cloud stays uniform and its
    mean stays at the room's centre (1.2-1.4 m from the robot); hearing "ここ わ げんかん だ よ"
    on the first step weights the particles by p(O_t | x, Θ) (ε = 0), whose two places (げんかん here,
    ごみばこ at the mirror place) differ by W's factor 90. Eq. 23 as printed (the joint) also
    holds the position density of the places, so the estimate moves onto げんかん's Gaussian:
    within a few cm of the robot in every trial, with the same keys, and so it does with the
    concept proposal (``concept_proposal=0.5``) on top. The conditional says which place, not
    where in it: the cloud keeps the half of the room that is げんかん's, whose weighted mean
    is 0.27 m from the robot."""
    from spcoa_jax.localize.mcl import MCLConfig
    from spcoa_jax.localize.run import localize

    problem = _mirror_room()
    theta, vocab = _two_place_theta()
    steps = problem.valid.shape[0]
    spoken = utterances(steps, problem.teach_steps, problem.test_sentences, vocab)
    keys = jax.random.split(jax.random.key(3), 8)
    def run(th, sp, fraction=0.0, conditional=False):
        evidence = None if th is None else speech_evidence(th, 0.0, conditional)
        return np.asarray(jax.vmap(lambda k: localize(
            k, arrays_only(problem), evidence, sp, num_particles=1000, config=MCLConfig(),
            global_start=True, concept_proposal=fraction)[0])(keys))

    plain, aided, proposed = run(None, None), run(theta, spoken), run(theta, spoken, 0.5)
    conditional = run(theta, spoken, conditional=True)
    assert np.isfinite(plain).all() and np.isfinite(aided).all() and np.isfinite(proposed).all()
    centre = np.linalg.norm(np.asarray(problem.stream.x_true)[:, :2] - [1.0, 1.5], axis=1)
    # a uniform cloud of 1,000 particles has its mean within ~4 cm of the centre (3σ)
    np.testing.assert_allclose(plain, np.broadcast_to(centre, plain.shape), atol=0.12)
    # the weighted mean of ~90 effective particles of σ = 0.2 m: within 0.1 m (4σ of the mean)
    assert aided.max() < 0.1
    # half the particles redrawn from p(x | O_t, Θ) at the utterance: more of them at げんかん
    assert proposed.max() < 0.1
    # the centroid of げんかん's half (the side of the bisector of the two places) is 0.27 m
    # from the robot; ~500 uniform particles put their mean within ~0.05 m of it
    assert conditional.max() < 0.4 and conditional.min() > 0.15


def test_a_new_epsilon_or_speech_term_reuses_the_compiled_run():
    """ε and the choice between the conditional and the joint are traced values of the speech
    evidence, not static settings: changing them does not compile the run again."""
    from spcoa_jax.localize.mcl import MCLConfig
    from spcoa_jax.localize.run import localize

    problem = _mirror_room()
    theta, vocab = _two_place_theta()
    spoken = utterances(problem.valid.shape[0], problem.teach_steps, problem.test_sentences, vocab)

    def run(epsilon, conditional):
        return localize(jax.random.key(0), arrays_only(problem),
                        speech_evidence(theta, epsilon, conditional), spoken, num_particles=100,
                        config=MCLConfig(), global_start=True)

    run(0.1, True)
    compiled = localize._cache_size()
    for epsilon, conditional in ((0.3, True), (0.0, False)):
        assert np.isfinite(np.asarray(run(epsilon, conditional)[0])).all()
    assert localize._cache_size() == compiled


@pytest.mark.slow
def test_room_test_run_is_the_same_route_in_every_trial():
    """The paper's test run (§V-C): the route and the utterance positions are shared by all
    trials, which differ in their noise; one visit per (place, name) pair, each hearing the
    held-out phrase; the robot starts where the first name is heard."""
    from spcoa_jax.localize.problem import world_test_problem
    from spcoa_jax.world.layouts import TEST_PHRASE, room

    a, b = world_test_problem("room", 0, 0), world_test_problem("room", 0, 1)
    np.testing.assert_array_equal(np.asarray(a.stream.x_true), np.asarray(b.stream.x_true))
    np.testing.assert_array_equal(a.teach_steps, b.teach_steps)
    assert a.test_sentences == b.test_sentences
    assert not np.allclose(np.asarray(a.stream.u), np.asarray(b.stream.u))
    world = room(0)
    pairs = sorted(n for names in world.place_names_kana for n in names)
    heard = sorted(s.split()[2] for s in a.test_sentences)
    assert heard == pairs and all(s == TEST_PHRASE.replace("**", s.split()[2])
                                  for s in a.test_sentences)
    x = np.asarray(a.stream.x_true)
    np.testing.assert_allclose(x[a.teach_steps[0], :2], np.asarray(a.stream.x0)[:2], atol=1e-6)
    assert a.teach_steps[0] < 10 and a.stream.z.shape[1] == 64 // 4
