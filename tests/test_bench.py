"""The ``spcoa bench`` commands run and print the JSON keys users script against (tiny sizes;
the numbers themselves are reported by the benchmarks, not asserted)."""

import json

from spcoa_jax.cli import main


def _bench(capsys, *argv):
    assert main(["bench", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_bench_gibbs(capsys):
    # one sampler only: a chain compiles in ~25 s even this small; both share the call
    out = _bench(capsys, "gibbs", "--chains", "2", "--N", "12", "--V", "9", "--L", "3", "--K",
                 "3", "--iterations", "2", "--repeats", "1", "--sampler", "collapsed")
    assert out["benchmark"] == "gibbs" and out["sampler"] == "collapsed"
    assert out["chain_iterations_per_s"] > 0 and out["chains"] == 2 and "device" in out


def test_bench_mcl(capsys):
    out = _bench(capsys, "mcl", "--particles", "64", "--steps", "3", "--repeats", "1")
    for key in ("beam_evals_per_s", "particle_steps_per_s", "particles", "beams", "steps",
                "device", "seconds", "run_s", "compile_s"):
        assert key in out
    assert out["particles"] == 64 and out["beam_evals_per_s"] > 0
    assert out["run_s"] == out["seconds"] > 0 and out["compile_s"] >= 0


def test_bench_segment_on_a_lattice_folder(capsys, step30_path):
    # the dev folder of real Julius lattices, as `spcoa segment --lattices` reads it
    folder = step30_path / "fst_gmm"
    out = _bench(capsys, "segment", "--lattices", str(folder), "--iterations", "2")
    assert out["lattices"] == str(folder) and out["utterances"] == 30
    assert out["iterations"] == 2 and out["utterance_iterations_per_s"] > 0
    assert out["arcs_mean"] > out["nodes_mean"] > 10   # real lattices: ~95 nodes, ~205 arcs
    assert out["run_s"] == out["seconds"] > 0 and out["compile_s"] > 0


def test_bench_segment_refuses_a_corpus_size_with_a_folder(capsys, step30_path):
    code = main(["bench", "segment", "--lattices", str(step30_path / "fst_gmm"), "--utterances",
                 "9"])
    assert code == 2 and "not both" in capsys.readouterr().err
