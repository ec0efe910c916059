"""The experiment layer's parts: config schema and overrides, the result store, summaries,
test-time word parsing."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from spcoa_jax.errors import SpcoaError
from spcoa_jax.experiments import config as cfg
from spcoa_jax.experiments.results import (
    Progress,
    append_line,
    conditions,
    read_results,
    summarize,
    summary_markdown,
)
from spcoa_jax.speech.reading import UNKNOWN_LOG_P, parse_words

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def _write(tmp_path, text, name="c.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("name", ["room", "floor", "noise_sweep"])
def test_shipped_world_configs_load(name):
    c = cfg.load_config(CONFIGS / f"{name}.toml")
    assert c.experiment.name == name
    assert c.world.source in ("room", "floor")
    assert conditions(c)[-1] == "mcl_baseline"
    assert cfg.from_dict(cfg.to_dict(c), "round trip") == c


def test_shipped_stress_config_loads_and_checks_its_keys():
    c = cfg.load_config(CONFIGS / "stress.toml")
    assert c.stress.datasets and set(c.stress.models) <= set(cfg.STRESS_MODELS)
    assert c.stress.first_seed >= 100   # development seeds, apart from the reported ones
    assert cfg.from_dict(cfg.to_dict(c), "round trip") == c
    with pytest.raises(SpcoaError, match="stress.models"):
        cfg.load_config(CONFIGS / "stress.toml", ['stress.models=["kmeans","oracle"]'])
    with pytest.raises(SpcoaError, match="stress.seeds"):
        cfg.load_config(CONFIGS / "stress.toml", ["stress.seeds=0"])


def test_shipped_sigverse_config_loads(sigverse_path):
    c = cfg.load_config(CONFIGS / "sigverse_v2.toml", [f"dataset.path={sigverse_path}"])
    assert c.dataset.path == str(sigverse_path)
    assert c.world.source == "dataset" and c.teaching.positions == "dataset"
    assert set(c.speech.methods) == {"lattice", "nbest1", "bos"}
    assert set(c.gibbs.models) == {"spcoa", "spcoa_paper", "dpm"}


def test_noise_sweep_lists_its_points():
    c = cfg.load_config(CONFIGS / "noise_sweep.toml")
    assert c.sweep == (("speech.noise", (0.0, 0.5, 1.0, 2.0)),)


BAD = [
    ("[gibs]\nchains = 3\n", "gibs", "unknown section"),
    ("[gibbs]\nchain = 3\n", "gibbs.chain", "unknown key"),
    ("[gibbs]\nchains = \"many\"\n", "gibbs.chains", "expected int"),
    ("[mcl]\nparticles = true\n", "mcl.particles", "expected int"),
    ("[experiment]\ntrials = 2.5\n", "experiment.trials", "expected int"),
    ("[mcl]\nparticles = 0\n", "mcl.particles", "> 0"),
    ("[mcl]\nspeech_epsilon = 1.0\n", "mcl.speech_epsilon", "< 1"),
    ("[mcl]\nspeech_likelihood = \"marginal\"\n", "mcl.speech_likelihood", "expected one of"),
    ("[speech]\nmethods = [\"lattice\", \"words\"]\n", "speech.methods", "expected distinct"),
    ("[speech]\nmethods = \"lattice\"\n", "speech.methods", "list of strings"),
    ("[speech]\ntype_moves = -1\n", "speech.type_moves", ">= 0"),
    ("[world]\nsource = \"moon\"\n", "world.source", "expected one of"),
    ("[world]\nsource = \"dataset\"\n[dataset]\npath = \"/nonexistent/SpCo\"\n", "dataset.path",
     "does not exist"),
    ("[sweep]\n\"speech.nosie\" = [1.0]\n", "speech.nosie", "unknown key"),
    ("[sweep]\n\"speech.noise\" = 1.0\n", "sweep.speech.noise", "non-empty list"),
    ("experiment = 3\n", "experiment", "expected a table"),
    ("[teaching]\npositions = \"dataset\"\n", "teaching.positions", "need world.source"),
    ("[dataset]\nlattices = \"/\"\n", "dataset.lattices", "need world.source"),
    ("[world]\nsource = \"dataset\"\n[dataset]\npath = \"/\"\nlattices = \"/nonexistent/lat\"\n",
     "dataset.lattices", "does not exist"),
    ("[dataset]\nlattice_format = \"htk\"\n", "dataset.lattice_format", "expected one of"),
    ("[learning]\nparticles = 0\n", "learning.particles", "expected a value > 0"),
    ("[learning]\nlag = -1\n", "learning.lag", "expected a value >= 0"),
    ("[learning]\nonline = 1\n", "learning.online", "expected"),
]


@pytest.mark.parametrize("text,key,what", BAD)
def test_bad_config_names_file_and_key(tmp_path, text, key, what):
    path = _write(tmp_path, text)
    with pytest.raises(SpcoaError) as err:
        cfg.load_config(path)
    message = str(err.value)
    assert str(path) in message and f"key '{key}'" in message and what in message


def test_bad_toml_names_file(tmp_path):
    path = _write(tmp_path, "[gibbs\nchains = 3\n")
    with pytest.raises(SpcoaError, match="expected TOML") as err:
        cfg.load_config(path)
    assert str(path) in str(err.value)


def test_missing_config_file(tmp_path):
    with pytest.raises(SpcoaError, match="cannot read"):
        cfg.load_config(tmp_path / "absent.toml")


def test_overrides_parse_as_toml_else_string(tmp_path):
    path = _write(tmp_path, "[gibbs]\nchains = 4\n")
    c = cfg.load_config(path, ["gibbs.chains=256", "speech.methods=[\"bos\"]",
                               "experiment.out=/tmp/some where", "gibbs.alpha=2",
                               "mcl.global_start=false"])
    assert c.gibbs.chains == 256
    assert c.speech.methods == ("bos",)
    assert c.experiment.out == "/tmp/some where"
    assert c.gibbs.alpha == 2.0 and isinstance(c.gibbs.alpha, float)
    assert c.mcl.global_start is False
    assert c.mcl.particles == cfg.MCL().particles  # untouched keys keep their defaults


@pytest.mark.parametrize("override,key", [("gibbs.chainz=3", "gibbs.chainz"),
                                          ("gibbs.chains=lots", "gibbs.chains"),
                                          ("nosection=3", "nosection")])
def test_bad_override_names_key(tmp_path, override, key):
    path = _write(tmp_path, "")
    with pytest.raises(SpcoaError) as err:
        cfg.load_config(path, [override])
    assert "--set" in str(err.value) and f"key '{key}'" in str(err.value)


def test_override_without_equals_sign(tmp_path):
    with pytest.raises(SpcoaError, match="section.key=value"):
        cfg.load_config(_write(tmp_path, ""), ["gibbs.chains"])


# --- the result store --------------------------------------------------------------------

def test_append_and_read_back(tmp_path):
    path = tmp_path / "results.jsonl"
    rows = [{"trial": t, "condition": c, "ARI_C": 0.1 * t}
            for t in range(3) for c in ("bos/spcoa", "mcl_baseline")]
    for r in rows:
        append_line(path, r)
    assert read_results(path) == rows


def test_torn_last_line_is_dropped_and_cut(tmp_path):
    path = tmp_path / "results.jsonl"
    good = [{"trial": 0, "condition": "bos/spcoa", "EAR": 0.5},
            {"trial": 0, "condition": "mcl_baseline", "EAR": 0.25}]
    for r in good:
        append_line(path, r)
    whole = path.read_bytes()
    with open(path, "ab") as f:  # what a kill in the middle of a write leaves
        f.write(b'{"trial": 1, "condition": "bos/sp')
    assert read_results(path) == good
    assert path.read_bytes() == whole
    append_line(path, {"trial": 1, "condition": "bos/spcoa"})
    assert [r["trial"] for r in read_results(path)] == [0, 0, 1]


def test_malformed_complete_line_is_an_error(tmp_path):
    path = tmp_path / "results.jsonl"
    path.write_text('{"trial": 0, "condition": "x"}\nnot json\n{"trial": 1, "condition": "x"}\n')
    with pytest.raises(SpcoaError) as err:
        read_results(path)
    assert str(path) in str(err.value) and "line 2" in str(err.value)


def test_line_without_trial_is_an_error(tmp_path):
    path = tmp_path / "results.jsonl"
    path.write_text('{"condition": "x"}\n')
    with pytest.raises(SpcoaError, match="line 1"):
        read_results(path)


def test_summary_matches_numpy():
    rng = np.random.default_rng(0)
    records = []
    for t in range(5):
        records.append({"trial": t, "condition": "lattice/spcoa", "ARI_C": float(rng.random()),
                        "loc_error_m": float(rng.random()), "seconds": 1.0})
        records.append({"trial": t, "condition": "lattice/dpm", "ARI_C": float(rng.random())})
        records.append({"trial": t, "condition": "mcl_baseline", "EAR": float(rng.random())})
    s = summarize(records, ["lattice/spcoa", "lattice/dpm", "mcl_baseline"])
    v = np.array([r["ARI_C"] for r in records if r["condition"] == "lattice/spcoa"])
    assert s["lattice/spcoa"]["ARI_C"] == pytest.approx({"mean": v.mean(), "std": v.std(), "n": 5})
    assert set(s["lattice/spcoa"]) == {"ARI_C", "loc_error_m"}      # seconds is not a metric
    assert set(s["lattice/dpm"]) == {"ARI_C"}                       # no localization for DPM
    assert set(s["mcl_baseline"]) == {"EAR"}
    table = summary_markdown(s, "t").split("\n## ")[0]    # the conditions (paired: test_paired)
    assert f"{v.mean():.3f} ± {v.std():.3f} (n=5)" in table and table.count("\n| ") == 5  # header, rule, 3 rows


def test_progress_bar_counts_each_kind_of_work_at_its_own_cost():
    out, now = io.StringIO(), [0.0]
    p = Progress({"fits": 4, "runs": 3}, {"fits": 1}, stream=out, width=8, clock=lambda: now[0])
    now[0] = 10.0
    p.advance("fits", 1, "a")             # 10 s a fit (the wall time since the start)
    assert p.eta() == (20.0, True)        # two fits left; the runs not measured yet: a bound
    assert "fits 2/4, runs 0/3" in out.getvalue() and "ETA ≥   20s" in out.getvalue()
    now[0] = 30.0
    p.advance("fits", 2, "b")
    now[0] = 100.0
    p.advance("runs", 1, "c", seconds=60.0)   # 60 s a run, as measured by the caller
    assert p.eta() == (120.0, False)      # two runs left, no fits: not 2 units at a fit's cost
    now[0] = 220.0
    p.advance("runs", 2, "d")
    text = out.getvalue()
    assert "fits 4/4, runs 3/3" in text and "[########]" in text and text.endswith("\n")


# --- reading test utterances with the learned words --------------------------------------

def test_parse_words_prefers_likely_words_and_skips_unknown():
    words = [(1, 2), (3,), (1,), (2,), (4, 5, 6)]
    counts = np.array([10.0, 5.0, 1.0, 1.0, 2.0])
    # (1 2) beats (1)(2); 9 is no word and is skipped; (4 5 6) is one word.
    assert parse_words([1, 2, 9, 3, 4, 5, 6], words, counts) == [0, 1, 4]
    # a word never counted is not in the dictionary
    assert parse_words([3], words, np.array([10.0, 0.0, 1.0, 1.0, 2.0])) == []
    assert parse_words([], words, counts) == []


def test_parse_words_is_the_exact_optimum():
    """Brute force over every split of a short string is the oracle."""
    rng = np.random.default_rng(1)
    words = [tuple(rng.integers(0, 4, size=rng.integers(1, 4))) for _ in range(12)]
    words = list(dict.fromkeys(words))
    counts = rng.integers(1, 20, size=len(words)).astype(float)
    log_p = np.log(counts / counts.sum())
    index = {w: j for j, w in enumerate(words)}
    s = list(rng.integers(0, 4, size=7))

    def best(i):
        if i == len(s):
            return 0.0, []
        options = [(UNKNOWN_LOG_P + best(i + 1)[0], best(i + 1)[1])]
        for e in range(i + 1, len(s) + 1):
            j = index.get(tuple(s[i:e]))
            if j is not None:
                v, rest = best(e)
                options.append((log_p[j] + v, [j] + rest))
        return max(options, key=lambda o: o[0])

    score, split = best(0)
    got = parse_words(s, words, counts)
    got_score = sum(log_p[j] for j in got) + UNKNOWN_LOG_P * (len(s) - sum(len(words[j]) for j in got))
    assert got_score == pytest.approx(score)
    assert got == split


def test_resolved_config_is_json():
    c = cfg.Config()
    assert json.loads(json.dumps(cfg.to_dict(c)))["gibbs"]["models"] == ["spcoa", "dpm"]


def _theta(rng, L, V, K=2, background=False):
    from spcoa_jax.concepts.hyper import Theta

    def norm(a):
        return np.log(a / a.sum(-1, keepdims=True)).astype(np.float32)

    extra = dict(log_W0=norm(rng.random(V)), log_lambda=np.float32(np.log(0.3))) if background \
        else {}
    return Theta(norm(rng.random((L, V))), rng.random((K, 2)).astype(np.float32),
                 np.tile(np.eye(2, dtype=np.float32), (K, 1, 1)), norm(rng.random((L, K))),
                 norm(rng.random(L)), **extra)


def test_padded_theta_gives_every_model_one_shape_and_keeps_its_token_model():
    import jax.numpy as jnp

    from spcoa_jax.concepts.likelihood import log_p_O, token_log_W
    from spcoa_jax.experiments.pipeline import padded_theta

    rng = np.random.default_rng(0)
    c = cfg.Config(mcl=cfg.MCL(max_vocab=8))
    O_t = jnp.array([1.0, 0.0, 2.0, 0.0, 1.0])
    for background in (False, True):
        theta = _theta(rng, 3, 5, background=background)
        padded = padded_theta(c, theta, "test")
        assert padded.log_W.shape == (3, 8) and padded.log_W0.shape == (8,)
        assert padded.log_lambda.shape == ()
        want = np.asarray(token_log_W(jax_tree(theta)))
        np.testing.assert_array_equal(np.asarray(token_log_W(padded))[:, :5], want)
        # the padding's words hold no mass: the same value (up to the sum's order)
        assert float(log_p_O(padded, jnp.pad(O_t, (0, 3)))) == pytest.approx(
            float(log_p_O(jax_tree(theta), O_t)), rel=1e-6)


def jax_tree(theta):
    import jax
    import jax.numpy as jnp

    return jax.tree.map(jnp.asarray, theta)


def test_the_paper_model_hears_names_as_eq_23_prints_them():
    """``<method>_spcoa_paper`` runs weight particles by the joint with ε = 0 whatever the
    config says; the engine's runs as ``mcl.speech_likelihood`` and ``mcl.speech_epsilon``."""
    from spcoa_jax.experiments.pipeline import speech_term

    c = cfg.with_value(cfg.Config(), "mcl.speech_epsilon", 0.5)
    assert speech_term(c, "lattice_spcoa_paper") == (0.0, False)
    assert speech_term(c, "lattice_spcoa") == (0.5, True)
    c = cfg.with_value(c, "mcl.speech_likelihood", "joint")
    assert speech_term(c, "bos_spcoa") == (0.5, False)


def test_development_trials_lie_apart_from_the_evaluation_trials():
    from spcoa_jax.experiments.runner import trial_range

    c = cfg.with_value(cfg.Config(), "experiment.trials", 3)
    assert trial_range(c) == range(0, 3)
    dev = cfg.with_value(c, "experiment.first_trial", cfg.DEV_FIRST_TRIAL)
    assert trial_range(dev) == range(1000, 1003)
    with pytest.raises(SpcoaError, match="experiment.first_trial"):
        cfg.with_value(c, "experiment.first_trial", -1)


def test_library_config_and_command_share_one_default_model():
    """fit's default ModelSpec is what ``spcoa learn`` and a config's [gibbs] fit by default;
    the DPM beside it keeps the switch model's one background (dpm_spec)."""
    import argparse

    from spcoa_jax.cli import learn as learn_cli
    from spcoa_jax.concepts.fit import ModelSpec
    from spcoa_jax.concepts.hyper import Hyper
    from spcoa_jax.experiments.learning import model_spec
    from spcoa_jax.experiments.pipeline import spec_of

    parser = argparse.ArgumentParser()
    learn_cli.add_arguments(parser)
    a = parser.parse_args(["--world", "room"])
    command = model_spec(a.model, Hyper(), words=a.word_selection, sampler=a.sampler,
                         hyper_prior=a.hyper_prior, split_merge=a.split_merge,
                         switch_start=a.switch_start)
    assert command == ModelSpec() == spec_of(cfg.Config(), "spcoa")
    assert ModelSpec().prior.beta_bg is not None and ModelSpec().words == "templates"
    dpm = spec_of(cfg.Config(), "dpm")
    assert (dpm.words, dpm.positions, dpm.hyper.K, dpm.prior.V0) == ("switch", False, 1, None)
