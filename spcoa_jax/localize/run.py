"""One test run of a localization problem and its metrics: MCL with fixed-lag smoothing from the
known start or from a uniform cloud (global localization), plain or concept-aided (the paper's
Algorithm 2), and the errors and EAR a batch of such runs reports."""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from spcoa_jax.localize.concept_mcl import SpeechEvidence, Utterances, concept_hooks, utterances
from spcoa_jax.localize.mcl import MCLConfig, mcl, particles_at, particles_uniform
from spcoa_jax.localize.problem import Problem, arrays_only, length_groups, scatter_rows
from spcoa_jax.metrics import ear, localization_error
from spcoa_jax.rows import row_width, run_rows


@partial(jax.jit, static_argnames=("num_particles", "config", "global_start", "concept_proposal"))
def localize(key, problem: Problem, evidence: SpeechEvidence | None = None,
             spoken: Utterances | None = None, *, num_particles: int, config: MCLConfig,
             global_start: bool, concept_proposal: float = 0.0):
    """One MCL run of ``problem`` → (filtered errors [T], smoothed errors [T]); with the speech
    evidence of learned concepts (:func:`~spcoa_jax.localize.concept_mcl.speech_evidence`: Θ, ε
    and the speech term, all traced) and the utterances ``spoken``, concept-aided MCL, which with
    ``concept_proposal`` > 0 also replaces up to that fraction of the particles at each
    utterance by draws from p(x | O_t, Θ) (:func:`concept_mcl.concept_proposal`)."""
    k_run, start = test_run_start(key, problem, num_particles, global_start)
    _, trace = mcl(k_run, start, problem.stream.u, problem.stream.z, problem.model, problem.noise,
                   test_run_config(config, global_start), grid=problem.grid,
                   **concept_hooks(evidence, spoken, concept_proposal, problem.grid))
    x_true = problem.stream.x_true
    return localization_error(trace.mean, x_true), localization_error(trace.smoothed, x_true)


def test_run_start(key, problem: Problem, num_particles: int, global_start: bool):
    """(the run's MCL key, its initial particles): uniform over free space (global
    localization) or all at the known start pose; one split of ``key``, so every consumer of a
    run's key (:func:`localize`, the runner's Fig. 11 re-runs) starts from the same cloud."""
    k_init, k_run = jax.random.split(key)
    if global_start:
        return k_run, particles_uniform(k_init, problem.grid, num_particles)
    return k_run, particles_at(problem.stream.x0, num_particles)


def test_run_config(config: MCLConfig, global_start: bool) -> MCLConfig:
    """The test run's MCL settings: a globally localizing filter has no known pose to hold on
    to, so it restarts when its cloud has left the free cells (``MCLConfig.restart_lost``)."""
    return config._replace(restart_lost=True) if global_start else config


class Rows(NamedTuple):
    """Errors and smoothed errors [S, T] of S runs, and valid [S, T]: their real steps."""

    err: np.ndarray
    smoothed: np.ndarray
    valid: np.ndarray


def localize_rows(keys, problems: list[Problem], evidence: SpeechEvidence | None = None,
                  vocab: tuple[str, ...] = (), word_weights=None, **static) -> Rows:
    """:func:`localize` of ``problems[s]`` with ``keys[s]``, concept-aided (hearing each
    problem's test sentences over ``vocab``) where ``evidence`` is given. Problems of one
    padded length run together, one row at the fixed width (:func:`~spcoa_jax.rows.row_width`),
    so a run's numbers do not depend on the runs beside it."""
    parts, valid = [], []
    for idx, b in length_groups(problems):
        rows = (keys[idx], arrays_only(b))
        valid.append((idx, b.valid))
        if evidence is None:
            parts.append((idx, run_rows(localize, *rows, chunk=row_width(), **static)))
            continue
        steps = b.valid.shape[1]
        spoken = jax.tree.map(lambda *xs: jnp.stack(xs), *[
            utterances(steps, t, s, vocab, word_weights)
            for t, s in zip(b.teach_steps, b.test_sentences)])
        parts.append((idx, run_rows(_aided, *rows, spoken, shared=(evidence,),
                                    chunk=row_width(), **static)))
    n = len(problems)
    return Rows(*(scatter_rows(n, [(idx, out[j]) for idx, out in parts]) for j in range(2)),
                scatter_rows(n, valid))


def _aided(key, problem, spoken, evidence, **static):
    return localize(key, problem, evidence, spoken, **static)


def summarize(err, err_smoothed, valid, teach_steps) -> dict:
    """The metrics of a batch of runs ([S, T] errors) and their means over the runs."""
    err, err_smoothed = np.asarray(err), np.asarray(err_smoothed)
    per_trial = {
        "mean_error_m": [float(e[v].mean()) for e, v in zip(err, valid)],
        "EAR": [float(ear(e[v])) for e, v in zip(err, valid)],
        # the fixed-lag smoothed trajectory (each step seen ``lag`` steps later; the last ``lag``
        # steps with what data remained): an offline estimate, not the filter's e_t
        "smoothed_mean_error_m": [float(e[v].mean()) for e, v in zip(err_smoothed, valid)],
        "smoothed_EAR": [float(ear(e[v])) for e, v in zip(err_smoothed, valid)],
        "filtered_teaching_error_m": [float(e[t].mean()) for e, t in zip(err, teach_steps)],
        "smoothed_teaching_error_m": [float(e[t].mean()) for e, t in zip(err_smoothed, teach_steps)],
        # at teaching steps a dataset's truth is exact (SIGVerseV2's is interpolated elsewhere)
        "filtered_teaching_EAR": [float(ear(e[t])) for e, t in zip(err, teach_steps)],
        "smoothed_teaching_EAR": [float(ear(e[t])) for e, t in zip(err_smoothed, teach_steps)],
    }
    out = {k: float(np.mean(v)) for k, v in per_trial.items()}
    out["steps"] = int(valid.sum(axis=1).max())
    out["trials"] = int(err.shape[0])
    out["per_trial"] = per_trial
    return out
