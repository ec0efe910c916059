"""One trial of the paper's pipeline, as functions the runner composes:

stream → MCL with fixed-lag smoothing → teaching positions x_{T_o};
sentences → simulated recognizer → segmentation (lattice | nbest1 | bos) → O_{T_o};
(x, O) → Gibbs chains (SpCoA) or the words-only DPM → Θ, C_t, i_t → ARI, PAR;
the held-out test utterances → recognizer → the learned words → concept-aided MCL (global
start) against plain MCL → e_t, EAR.

Trial t's key is ``fold_in(root, t)``; every stage folds in a fixed stage number, and every
condition its index in :data:`~spcoa_jax.speech.segment.METHODS` ×
:data:`~spcoa_jax.experiments.config.MODELS`, so a condition's numbers do not depend on which
other conditions or trials run beside it (what makes resuming and sharding exact).
"""

from __future__ import annotations

import time
from functools import partial
from pathlib import Path
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from spcoa_jax.concepts.fit import FitResult, ModelSpec, fit, selected_state
from spcoa_jax.concepts.hyper import ABSENT_LOG_W, Hyper, Theta
from spcoa_jax.concepts.online import GRIDS, OnlineSettings, learn_online, particle_theta
from spcoa_jax.errors import SpcoaError
from spcoa_jax.experiments.config import MODELS, Config, dataset_folder
from spcoa_jax.experiments.hearing import FIT, LOCALIZE, SMOOTH, WORLD, Heard
from spcoa_jax.experiments.learning import model_spec, names_of, words_only
from spcoa_jax.experiments.teaching import (
    Teaching,
    ari_against,
    dataset_teaching,
    place_name_par,
    world_teaching,
)
from spcoa_jax.localize.concept_mcl import (
    SpeechEvidence,
    Utterances,
    concept_hooks,
    speech_evidence,
    utterances,
)
from spcoa_jax.localize.mcl import MCLConfig, mcl, particles_at
from spcoa_jax.localize.problem import (
    Problem,
    arrays_only,
    data_problem,
    length_groups,
    scatter_rows,
    trial_problem,
)
from spcoa_jax.localize.run import localize, test_run_config, test_run_start
from spcoa_jax.robot.grid import OccupancyGrid
from spcoa_jax.rows import row_width, run_rows
from spcoa_jax.speech.lattice_folder import read_lattice_folder
from spcoa_jax.speech.online_segment import known_words
from spcoa_jax.speech.segment import METHODS
from spcoa_jax.speech.syllables import sentence_to_words
from spcoa_jax.world.scenario import make_test_trial, make_trial
from spcoa_jax.world.spcodataset import load_spcodataset, position_report


class TrialInput(NamedTuple):
    """Trial t before learning: its teaching data (``teaching.x`` is replaced by the positions
    ``teaching.positions`` says), the reference words, the teaching stream (``problem``, which
    the smoother reads) and the stream of its localization test run (``test``: a dataset's own
    stream; in a built-in world a fresh route with fresh noise, one visit to each place). A
    dataset without a stream has neither (``None``: nothing to localize on); one with real
    lattices brings them (``lattices``, one per sentence), which then replace the simulated
    recognizer's."""

    teaching: Teaching
    reference: list                  # per sentence, the words as syllable tuples
    problem: Problem | None
    x_true: np.ndarray               # [N, 2] true teaching positions
    dataset_x: np.ndarray | None     # [N, 2] the dataset's own x_{T_o} (SpCoDataset only)
    test: Problem | None
    lattices: list | None = None     # the utterances' real lattices (dataset.lattices)
    grid: OccupancyGrid | None = None  # the map the artifacts draw on (the problem's, if any)

    @property
    def localizes(self) -> bool:
        return self.test is not None


class Learned(NamedTuple):
    """One (trial, method, model) after Gibbs: the selected chain, its metrics and (for a model
    with positions) its concepts' names (:func:`~spcoa_jax.experiments.learning.names_of`)."""

    fit: FitResult
    theta: Theta                     # the selected chain's Θ over the discovered words
    C: np.ndarray
    i: np.ndarray
    word_weights: np.ndarray         # [V] the weights the words' counts were fitted with
    metrics: dict
    seconds: float
    names: dict | None = None


def trial_key(config: Config, trial: int):
    return jax.random.fold_in(jax.random.key(config.experiment.seed), trial)


def hyper_of(config: Config) -> Hyper:
    g = config.gibbs
    return Hyper(L=g.L, K=g.K, alpha=g.alpha, gamma=g.gamma, beta0=g.beta0, kappa0=g.kappa0,
                 V0=((g.V0, 0.0), (0.0, g.V0)), nu0=g.nu0, G=g.G, eta=g.eta)


def spec_of(config: Config, model: str) -> ModelSpec:
    """What ``model`` fits with under the config's [gibbs] settings."""
    g = config.gibbs
    return model_spec(model, hyper_of(config), words=g.words, sampler=g.sampler,
                      hyper_prior=g.hyper_prior, split_merge=g.split_merge,
                      switch_start=g.switch_start)


class DatasetSource:
    """A SpCoDataset folder (and its real lattices, if any), loaded once: every trial shares its
    stream, sentences and lattices. A folder without ``stream_data/`` and a map (CC4F, a
    building given as teaching files) has no problem: its trials learn and are not localized."""

    def __init__(self, config: Config):
        folder, d = dataset_folder(config), config.dataset
        self.data = load_spcodataset(folder, units=d.units or None)
        located = self.data.stream is not None and self.data.grid is not None
        if not located and smooths_teaching(config):
            raise SpcoaError("the dataset has no stream_data/ and map to smooth teaching "
                             "positions on; set teaching.positions = \"dataset\"", path=folder,
                             key="teaching.positions")
        # the test run's setting
        self.problem = (data_problem(folder, tracking=not config.mcl.global_start, data=self.data)
                        if located else None)
        self.folder = folder
        self.lattices = None if not d.lattices else dataset_lattices(
            Path(d.lattices), d.lattice_format, len(self.data.sentences))

    def trial(self) -> TrialInput:
        d = self.data
        x_true = np.asarray(d.x_true if d.x_true is not None else d.x, np.float32)
        reference = [sentence_to_words(s, path=self.folder) for s in d.sentences]
        return TrialInput(dataset_teaching(d), reference, self.problem, x_true,
                          np.asarray(d.x, np.float32), self.problem, self.lattices, d.grid)


def dataset_lattices(folder: Path, fmt: str, utterances: int) -> list:
    """The lattices of ``folder`` (:func:`~spcoa_jax.speech.lattice_folder.read_lattice_folder`),
    one per utterance of the dataset, or SpcoaError naming the folder and both counts."""
    lattices = read_lattice_folder(folder, fmt=fmt).lattices
    if len(lattices) != utterances:
        raise SpcoaError(f"{len(lattices)} lattices for the dataset's {utterances} utterances; "
                         "expected one lattice per utterance, in the dataset's order",
                         path=folder, key="dataset.lattices")
    return lattices


def world_trial(source: str, key) -> TrialInput:
    """A generated trial of a built-in world (its seed drawn from the trial's key), tested on
    the world's test route (:func:`~spcoa_jax.world.scenario.make_test_trial`), not on the
    teaching stream it learned from."""
    seed = int(jax.random.randint(jax.random.fold_in(key, WORLD), (), 0, 2**31 - 1))
    trial = make_trial(source, seed)
    teaching = world_teaching(trial)
    problem = trial_problem(trial)
    return TrialInput(teaching, [sentence_to_words(s) for s in trial.sentences], problem,
                      teaching.x, None, trial_problem(make_test_trial(source, seed, 0)),
                      grid=problem.grid)


class TrialSource(NamedTuple):
    """trial: trial index → its TrialInput; positions: for a dataset, the unit its positions
    were read in and their extent (:func:`~spcoa_jax.world.spcodataset.position_report`);
    localizes: whether its trials have a stream to localize on."""

    trial: Callable[[int], TrialInput]
    positions: dict | None
    localizes: bool = True


def make_source(config: Config) -> TrialSource:
    """The trials of the config's world or dataset."""
    if config.world.source == "dataset":
        source = DatasetSource(config)
        return TrialSource(lambda trial: source.trial(), position_report(source.data),
                           source.problem is not None)
    return TrialSource(lambda trial: world_trial(config.world.source, trial_key(config, trial)),
                       None)


def mcl_config(config: Config, lag: int = 0) -> MCLConfig:
    return MCLConfig(resampler=config.mcl.resampler, ess_threshold=config.mcl.ess_threshold,
                     lag=lag)


@partial(jax.jit, static_argnames=("num_particles", "config"))
def smoothed_path(key, problem: Problem, *, num_particles: int, config: MCLConfig):
    """[T, 3] fixed-lag smoothed poses of MCL tracking from the known start (the teaching run)."""
    _, trace = mcl(key, particles_at(problem.stream.x0, num_particles), problem.stream.u,
                   problem.stream.z, problem.model, problem.noise, config)
    return trace.smoothed


def smooths_teaching(config: Config) -> bool:
    """Whether the teaching positions come from MCL and the smoother (not the truth or the
    dataset's own)."""
    return config.teaching.positions not in ("true", "dataset")


def teaching_positions(config: Config, trials: list[int], inputs: list[TrialInput]) -> list:
    """x_{T_o} [N, 2] per trial as ``teaching.positions`` says; the smoother runs the trials
    of one length together (:func:`~spcoa_jax.localize.problem.length_groups`), one row at the
    fixed width, so a trial's positions do not depend on the trials beside it."""
    if not smooths_teaching(config):
        return [i.x_true if config.teaching.positions == "true" else i.dataset_x
                for i in inputs]
    keys = jnp.stack([jax.random.fold_in(trial_key(config, t), SMOOTH) for t in trials])
    paths = scatter_rows(len(inputs), [
        (idx, run_rows(smoothed_path, keys[idx], arrays_only(batch), chunk=row_width(),
                       num_particles=config.mcl.particles,
                       config=mcl_config(config, config.mcl.lag)))
        for idx, batch in length_groups([i.problem for i in inputs])])
    return [p[i.problem.teach_steps, :2].astype(np.float32) for p, i in zip(paths, inputs)]


def learn(config: Config, key, x, inp: TrialInput, heard: Heard, method: str,
          model: str) -> Learned:
    """One condition learned: SpCoA on (x, O) by Gibbs (or online, ``learning.online``) or the
    DPM on O alone; ARI of C and i against the labels and places, and for SpCoA the PAR of the
    name it says at each place."""
    start = time.perf_counter()
    g, spec = config.gibbs, spec_of(config, model)
    k = jax.random.fold_in(jax.random.fold_in(key, FIT),
                           METHODS.index(method) * len(MODELS) + MODELS.index(model))
    O = np.asarray(heard.segmentation.O, np.float32)
    if config.learning.online and model == "spcoa":
        r, weights = None, np.ones(O.shape[1], np.float32)
        theta, C, i = learned_online(config, k, x, heard, spec.hyper)
    else:
        r = fit(k, x, O, spec, chains=g.chains, iterations=g.iterations, anneal=g.anneal,
                select=g.select)
        s = selected_state(r)
        theta, C, i, weights = s.theta, s.C, s.i, np.asarray(r.word_weights)
    t = inp.teaching
    metrics = {"ARI_C": ari_against(C, t.labels, spec.hyper.L),
               "PAR_sentence": heard.par_sentence}
    # theta: log W over the discovered words (fit cuts it back to them)
    if spec.positions:  # the DPM has no position distributions, hence no i_t and no names
        metrics["ARI_i"] = ari_against(i, t.spots, spec.hyper.K)
        metrics["PAR_name"] = float(np.mean(place_name_par(
            words_only(theta, heard.n_words), t._replace(x=np.asarray(x)), heard.word_syllables)))
    names = (names_of(theta, C, O, heard.segmentation.vocab, spec.hyper.L)
             if spec.positions else None)
    return Learned(r, theta, np.asarray(C), np.asarray(i), weights, metrics,
                   heard.seconds + time.perf_counter() - start, names)


def learned_online(config: Config, key, x, heard: Heard, hyper: Hyper) -> tuple[Theta,
                                                                              np.ndarray,
                                                                              np.ndarray]:
    """SpCoA learned online (``learning.*``): the events in teaching order, each with the words
    known by then (the vocabulary is in order of first use) and its syllable features; the
    selected particle's Θ (drawn given its indices, over the heard columns) and C, i."""
    lc = config.learning
    grids = GRIDS if config.gibbs.hyper_prior else (None, None, None)
    settings = OnlineSettings(lc.particles, lc.lag, lc.sweeps, grids=grids,
                              segment_sweeps=lc.segment_sweeps)
    O = np.asarray(heard.segmentation.O)
    words, features = O[:, :heard.n_words], O[:, heard.n_words:]
    ids = np.array([heard.word_syllables[j][0] for j in range(heard.n_words, O.shape[1])],
                   np.int32)
    syllables = ([np.repeat(ids, f.astype(int)) for f in features] if ids.size else None)
    known = np.maximum(known_words(words), 1)
    r = learn_online(key, x, lambda t: words[t, :known[t]], hyper, settings,
                     syllables=syllables)
    best = jax.tree.map(lambda a: a[r.best], r.particles.stats)
    theta = particle_theta(jax.random.fold_in(key, len(x)), best, r.particles.h[r.best],
                           hyper, heard.n_words, r.centre, ids)
    return theta, r.C, r.i


def padded_theta(config: Config, theta: Theta, where: str) -> Theta:
    """Θ with log W (and log W_0) padded to ``mcl.max_vocab`` words; a Θ without background
    words gets λ = 1, so that every condition's Θ has one shape (the same token model)."""
    V = theta.log_W.shape[1]
    if V > config.mcl.max_vocab:
        raise SpcoaError(f"{where} learned {V} words, more than mcl.max_vocab = "
                         f"{config.mcl.max_vocab}; raise it", key="mcl.max_vocab")
    pad = config.mcl.max_vocab - V
    log_W = jnp.pad(jnp.asarray(theta.log_W), ((0, 0), (0, pad)), constant_values=ABSENT_LOG_W)
    if theta.log_W0 is None:
        log_W0, log_lambda = jnp.full(config.mcl.max_vocab, ABSENT_LOG_W), jnp.float32(0.0)
    else:
        log_W0 = jnp.pad(jnp.asarray(theta.log_W0), (0, pad), constant_values=ABSENT_LOG_W)
        log_lambda = theta.log_lambda
    return jax.tree.map(jnp.asarray, theta._replace(log_W=log_W, log_W0=log_W0,
                                                    log_lambda=log_lambda))


def test_utterances(config: Config, problem: Problem, words, vocab, word_weights,
                    syllables=None) -> Utterances:
    """The test run's hook data: the learned words (and, with a vocabulary of syllable features,
    the 1-best ``syllables``) heard at the teaching steps, over the padded vocabulary."""
    steps, V = problem.stream.u.shape[0], config.mcl.max_vocab
    pad = V - len(vocab)
    vocab = tuple(vocab) + tuple(f"<pad{j}>" for j in range(pad))
    weights = np.concatenate([np.asarray(word_weights, np.float32), np.zeros(pad, np.float32)])
    return utterances(steps, problem.teach_steps, words, vocab, weights, syllables)


class Run(NamedTuple):
    """One test run of MCL: plain (``theta`` and ``spoken`` None) or concept-aided."""

    trial: int
    name: str                        # "mcl_baseline" or "<method>_spcoa"
    problem: Problem
    theta: Theta | None
    spoken: Utterances | None


def speech_term(config: Config, run_name: str) -> tuple[float, bool]:
    """(ε, conditional) of a concept-aided run: the paper's model as printed
    (``<method>_spcoa_paper``) hears names as eq. 23 prints it, the joint p(O_t, x | Θ) with
    ε = 0; the engine's model as ``mcl.speech_likelihood`` and ``mcl.speech_epsilon`` say."""
    if run_name.endswith("_spcoa_paper"):
        return 0.0, False
    return config.mcl.speech_epsilon, config.mcl.speech_likelihood == "conditional"


def run_key(config: Config, run: Run):
    """Every test run of a trial starts from the same key: the conditions differ only in Θ."""
    return jax.random.fold_in(trial_key(config, run.trial), LOCALIZE)


@partial(jax.jit, static_argnames=("num_particles", "config", "global_start", "concept_proposal"))
def utterance_particles(key, problem: Problem, evidence: SpeechEvidence, O, heard, step, *,
                        num_particles: int, config: MCLConfig, global_start: bool,
                        concept_proposal: float = 0.0):
    """Fig. 11: the particles of the concept-aided run just before and just after the utterance
    at ``step``. The stream (cut to a window holding ``step``) turns into steps that change
    nothing after step − 1 and after ``step``; with the run's own key this is exactly the
    state of :func:`~spcoa_jax.localize.run.localize` at those steps."""
    k_run, start = test_run_start(key, problem, num_particles, global_start)
    run_config = test_run_config(config, global_start)
    t = jnp.arange(problem.stream.u.shape[0])

    def upto(last):
        live = t <= last
        u = jnp.where(live[:, None], problem.stream.u, 0.0)
        z = jnp.where(live[:, None], problem.stream.z, problem.sensor.max_range)
        spoken = Utterances(heard & live, O)
        final, _ = mcl(k_run, start, u, z, problem.model, problem.noise, run_config,
                       grid=problem.grid,
                       **concept_hooks(evidence, spoken, concept_proposal, problem.grid))
        return final

    return upto(step - 1), upto(step)


def _aided(key, problem: Problem, evidence: SpeechEvidence, O, heard, gate=None, **static):
    return localize(key, problem, evidence, Utterances(heard, O, gate), **static)


def localization_batch(config: Config, runs: list[Run]):
    """Errors [R, T] of every run and, per concept-aided run, the particles around its first
    utterance. Runs of one length go together (:func:`~spcoa_jax.localize.problem.
    length_groups`), each computed at the fixed width: a run's numbers do not depend on the
    runs beside it, so ``experiment.batch`` only bounds memory."""
    parts, particles = [], {}
    for idx, batch in length_groups([r.problem for r in runs]):
        err, near = _localize_group(config, [runs[k] for k in idx], arrays_only(batch))
        parts.append((idx, err))
        particles.update({int(idx[j]): v for j, v in near.items()})
    return scatter_rows(len(runs), parts), particles


def _localize_group(config: Config, runs: list[Run], batch: Problem):
    """:func:`localization_batch` for runs of one padded length (``batch``: their problems).

    Plain runs carry no hook. Each concept-aided run passes its own schedule; at width 1 the
    hooks' ``lax.cond`` stays a branch, so silent steps cost nothing. At a wider width the
    union of the chunk's schedules gates the cond (:class:`~spcoa_jax.localize.concept_mcl.
    Utterances`) and each run's own schedule masks its term."""
    steps = batch.stream.u.shape[1]
    keys = jnp.stack([run_key(config, r) for r in runs])
    static = dict(chunk=row_width(), num_particles=config.mcl.particles,
                  config=mcl_config(config), global_start=config.mcl.global_start,
                  concept_proposal=config.mcl.concept_proposal)
    rows = lambda ks: jax.tree.map(lambda a: a[np.asarray(ks)], (keys, batch))
    plain = [k for k, r in enumerate(runs) if r.theta is None]
    aided = [k for k, r in enumerate(runs) if r.theta is not None]
    err = np.zeros((len(runs), steps), np.float32)
    if plain:
        err[plain] = run_rows(localize, *rows(plain), **static)[0]
    particles = {}
    if not aided:
        return err, particles
    # ε and the speech term are traced, per run: a new ε reuses the compiled scan
    evidence = jax.tree.map(lambda *xs: jnp.stack(xs), *[
        speech_evidence(runs[k].theta, *speech_term(config, runs[k].name)) for k in aided])
    O = jnp.stack([_pad_steps(runs[k].spoken.O, steps) for k in aided])
    heard = np.stack([_pad_steps(runs[k].spoken.heard, steps) for k in aided])
    gate = (jnp.asarray(heard.any(axis=0)),) if row_width() > 1 else ()
    err[aided] = run_rows(_aided, *rows(aided), evidence, O, jnp.asarray(heard), shared=gate,
                          **static)[0]
    # the particles around each run's first utterance, on a window of its own length
    first = [int(runs[k].problem.teach_steps[0]) for k in aided]
    cut = [runs[k].problem._replace(stream=jax.tree.map(
        lambda a: a[:f + 1] if a.ndim > 1 else a, runs[k].problem.stream),
        valid=runs[k].problem.valid[:f + 1]) for k, f in zip(aided, first)]
    for idx, window in length_groups(cut):
        w, ks = window.stream.u.shape[1], [aided[j] for j in idx]
        before, after = run_rows(utterance_particles, keys[np.asarray(ks)], arrays_only(window),
                                 jax.tree.map(lambda a: a[idx], evidence), O[idx, :w],
                                 jnp.asarray(heard[idx, :w]),
                                 jnp.asarray(np.array(first)[idx]), **static)
        for j, k in enumerate(ks):
            particles[k] = (jax.tree.map(lambda a: a[j], before),
                            jax.tree.map(lambda a: a[j], after), first[idx[j]])
    return err, particles


def _pad_steps(a, steps: int):
    """A per-step array [T, ...] padded with zeros (silence) to ``steps``."""
    a = np.asarray(a)
    return np.pad(a, [(0, steps - a.shape[0])] + [(0, 0)] * (a.ndim - 1))
