"""The ``spcoa localize`` pipeline: problems, padding, concept utterances and the summary."""

import jax
import jax.numpy as jnp
import numpy as np

from spcoa_jax.localize.command import summarize
from spcoa_jax.localize.concept_mcl import bag_of_words, utterances
from spcoa_jax.localize.problem import Problem, pad, stack
from spcoa_jax.localize.sensor import likelihood_field, likelihood_field_params, make_sensor
from spcoa_jax.localize.motion import make_noise
from spcoa_jax.localize.mcl import mcl, particles_at
from spcoa_jax.world.grid import make_grid
from spcoa_jax.world.stream import Stream


def _problem(steps, seed):
    rng = np.random.default_rng(seed)
    occ = np.zeros((20, 30), np.float32)
    occ[0] = occ[-1] = occ[:, 0] = occ[:, -1] = 1
    sensor = make_sensor(8, np.pi, 2.0)
    u = jnp.asarray(np.column_stack([np.zeros(steps), np.full(steps, 0.02), np.zeros(steps)]), jnp.float32)
    z = jnp.asarray(rng.uniform(0.2, 2.0, (steps, 8)), jnp.float32)
    x = jnp.asarray(np.column_stack([0.3 + 0.02 * np.arange(1, steps + 1), np.full(steps, 0.5), np.zeros(steps)]), jnp.float32)
    return Problem(make_grid(occ, 0.05), sensor, likelihood_field_params(), make_noise(0.01, 0.01, 0.01, 0.01),
                   Stream(u, z, x, jnp.array([0.3, 0.5, 0.0])), np.array([1, steps - 1]),
                   np.ones(steps, bool), ("a", "b"))


def test_padding_changes_nothing():
    """Padded steps (no motion, max-range scans) leave the particles and their weights as they were."""
    p = _problem(6, 0)
    padded = pad(p, 10)
    assert padded.stream.u.shape == (10, 3) and padded.valid.tolist() == [True] * 6 + [False] * 4
    model = likelihood_field(p.grid, p.sensor, p.lf_params)
    key = jax.random.key(0)
    a, _ = mcl(key, particles_at(p.stream.x0, 50), p.stream.u, p.stream.z, model, p.noise)
    b, _ = mcl(key, particles_at(p.stream.x0, 50), padded.stream.u, padded.stream.z, model, p.noise)
    np.testing.assert_allclose(np.asarray(b.log_w), np.asarray(a.log_w), atol=1e-5)


def test_stack_pads_to_the_longest_and_keeps_text_apart():
    batch = stack([_problem(6, 0), _problem(9, 1)])
    assert batch.stream.u.shape == (2, 9, 3)
    assert batch.valid.sum(axis=1).tolist() == [6, 9]
    assert batch.test_sentences == [("a", "b"), ("a", "b")]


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
    assert out["steps"] == 3 and out["trials"] == 2


def test_bag_of_words_matches_kana_and_romaji_vocabularies():
    assert bag_of_words("ここ わ げんかん だ よ", ("げんかん", "ここ", "です")).tolist() == [1, 1, 0]
    assert bag_of_words("ここ わ げんかん だ よ", ("geNkaN", "koko")).tolist() == [1, 1]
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
