"""Lattice statistics (``spcoa segment --stats``) against hand-counted lattices, and the command
on the dev folder of real Julius lattices beside the simulated recognizer."""

import json

import numpy as np
import pytest

from spcoa_jax.cli import main
from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.lattice import Lattice, chain
from spcoa_jax.speech.lattice_stats import lattice_statistics, path_errors


def _two_paths():
    """0→1→3 says [1, 2] (scores −1 each, the Viterbi path), 0→2→3 says [1, 3] (−2 each)."""
    return Lattice(np.array([0, 1, 0, 2], np.int32), np.array([1, 3, 2, 3], np.int32),
                   np.array([1, 2, 1, 3], np.int32), np.array([-1, -1, -2, -2], np.float32),
                   np.array([-np.inf, -np.inf, -np.inf, 0.0], np.float32))


def test_statistics_of_hand_counted_lattices():
    lats = [chain([4, 5, 6], -0.5), _two_paths()]
    refs = [[4, 5, 6], [1, 3]]
    s = lattice_statistics(lats, refs)
    assert s["utterances"] == 2 and s["syllables_per_utterance"] == 2.5
    assert s["nodes_per_utterance"] == 4.0 and s["arcs_per_utterance"] == 3.5
    assert s["nodes_per_syllable"] == 8 / 5 and s["arcs_per_syllable"] == 7 / 5
    # the chain is exact; the two-path lattice's Viterbi path errs once, its other path not
    assert s["viterbi_error"] == pytest.approx(1 / 5) and s["oracle_error"] == 0.0
    scores = np.array([-0.5] * 3 + [-1, -1, -2, -2])
    assert s["arc_score_mean"] == pytest.approx(scores.mean())
    assert s["arc_score_sd"] == pytest.approx(scores.std())
    assert s["arc_score_q50"] == pytest.approx(np.quantile(scores, 0.5))
    assert "viterbi_error" not in lattice_statistics(lats)


def test_path_errors_count_edits():
    assert path_errors([1, 2, 3], [1, 2, 3]) == 0
    assert path_errors([1, 9, 3], [1, 2, 3]) == 1          # a substitution
    assert path_errors([1, 3], [1, 2, 3]) == 1             # a deletion
    assert path_errors([1, 2, 2, 3], [1, 2, 3]) == 1       # an insertion


def test_statistics_refuse_mismatched_references():
    with pytest.raises(SpcoaError, match="1 references for 2 lattices"):
        lattice_statistics([chain([1]), chain([2])], [[1]])


def test_stats_command_sets_real_lattices_beside_the_simulated_recognizer(capsys, step30_path):
    code = main(["segment", "--stats", "--lattices", str(step30_path / "fst_gmm"), "--reference",
                 str(step30_path / "reference.txt")])
    assert code == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    real, simulated = out["stats"]["lattices"], out["stats"]["simulated"]
    assert real["utterances"] == simulated["utterances"] == 30
    assert real["syllables_per_utterance"] == simulated["syllables_per_utterance"]
    for s in (real, simulated):
        assert 0 <= s["oracle_error"] <= s["viterbi_error"] <= 1
    # Julius's dictionary held some syllable groups whole (こちら, けいじょ); the simulator joins
    # arcs as often (calibrated on these lattices: 0.33 against 0.34)
    assert 0.05 < real["multi_syllable_arc_share"] < 0.5
    assert abs(simulated["multi_syllable_arc_share"] - real["multi_syllable_arc_share"]) < 0.1
    # the simulator is calibrated to these lattices (recognizer.channel)
    for k in ("nodes_per_syllable", "arcs_per_syllable"):
        assert simulated[k] == pytest.approx(real[k], rel=0.2), k
    for k, tol in (("viterbi_error", 0.05), ("oracle_error", 0.03), ("arc_score_q50", 1.0)):
        assert abs(simulated[k] - real[k]) < tol, k
