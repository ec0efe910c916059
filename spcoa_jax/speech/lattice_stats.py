"""What a recognizer's lattices look like, to set a simulated recognizer beside a real one: their
size per spoken syllable, their arc scores, and how far their Viterbi and their best (oracle)
paths are from what was said (the errors per reference syllable, as PER/WER are counted)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.speech.discovery import Spoken, heard, seed_keys, spoken_syllables
from spcoa_jax.speech.lattice import Lattice, best_path, chain, oracle_errors

SCORE_QUANTILES = (0.05, 0.5, 0.95)


def path_errors(path: Sequence[int], reference: Sequence[int]) -> int:
    """Syllable edits (substitutions, insertions, deletions) between a path and the reference."""
    return oracle_errors(chain(path), reference)


def lattice_statistics(lattices: Sequence[Lattice], references=None) -> dict:
    """Pooled over the corpus: nodes and arcs per utterance, the arc log-scores' mean, sd and
    quantiles; with ``references`` (each utterance's spoken syllables) also per spoken syllable,
    and the Viterbi and oracle paths' syllable error rates. Lattices hold one syllable per arc
    (a reader splits an arc of several syllables), so "arcs" counts syllable arcs;
    ``multi_syllable_arc_share`` is the share of them that came from such a split."""
    if not lattices:
        raise SpcoaError("no lattices to describe", key="lattices")
    nodes = np.array([l.n_nodes for l in lattices], np.float64)
    arcs = np.array([l.src.size for l in lattices], np.float64)
    scores = np.concatenate([l.score for l in lattices]).astype(np.float64)
    scores = scores[np.isfinite(scores)]
    # a syllable arc of a file's multi-syllable arc starts or ends at a joined node
    within = sum(int((l.joined[l.src] | l.joined[l.dst]).sum()) for l in lattices if l.joined is not None)
    out = {"utterances": len(lattices), "nodes_per_utterance": float(nodes.mean()),
           "arcs_per_utterance": float(arcs.mean()),
           "multi_syllable_arc_share": within / max(float(arcs.sum()), 1.0),
           "arc_score_mean": float(scores.mean()) if scores.size else float("nan"),
           "arc_score_sd": float(scores.std()) if scores.size else float("nan"),
           **{f"arc_score_q{round(100 * q):02d}": float(np.quantile(scores, q)) if scores.size
              else float("nan") for q in SCORE_QUANTILES}}
    if references is None:
        return out
    if len(references) != len(lattices):
        raise SpcoaError(f"{len(references)} references for {len(lattices)} lattices",
                         key="references")
    spoken = float(sum(len(r) for r in references))
    if spoken == 0:
        raise SpcoaError("the references hold no syllable", key="references")
    viterbi = sum(path_errors(best_path(l), r) for l, r in zip(lattices, references))
    oracle = sum(oracle_errors(l, r) for l, r in zip(lattices, references))
    out.update({"syllables_per_utterance": spoken / len(lattices),
                "nodes_per_syllable": float(nodes.sum()) / spoken,
                "arcs_per_syllable": float(arcs.sum()) / spoken,
                "viterbi_error": viterbi / spoken, "oracle_error": oracle / spoken})
    return out


def beside_simulator(spoken: Spoken, seed: int = 0, noise: float = 1.0) -> dict:
    """Side by side on the same utterances: ``"lattices"``, the statistics of the lattices read
    (if any), and ``"simulated"``, the simulated recognizer's of the same reference (if there is
    one), recognized as seed ``seed`` is recognized for word discovery."""
    reference = spoken_syllables(spoken)
    out = {}
    if spoken.lattices is not None:
        out["lattices"] = lattice_statistics(spoken.lattices, reference)
    if reference is not None:
        simulated = heard(seed_keys(seed)[0], spoken._replace(lattices=None), noise)
        out["simulated"] = lattice_statistics(simulated, reference)
    return out
