"""Concept-aided MCL (the paper's Algorithm 2 with eq. 23): when an utterance is heard, each
particle's weight is multiplied by p(O_t | x_t, Θ) of the learned spatial concepts.

It plugs into :func:`spcoa_jax.localize.mcl.mcl` through the hooks (:func:`concept_hooks`), so
MCL itself knows nothing of words.

The weight is by default the proper conditional p(O_t | x_t, Θ) = Σ_l p(O_t | W_l)
p(C_t = l | x_t, Θ), the likelihood that eq. 22 and line 7 of Algorithm 2 multiply in; eq. 23
as printed (``conditional=False``) is the joint p(O_t, x_t | Θ) = p(O_t | x_t, Θ) p(x_t | Θ),
whose extra factor, the density of the teaching positions, is a position prior that it
multiplies in again at every utterance whatever was heard. Where the learned Gaussians are
tight and sit off the robot's true positions, that prior takes the particles at the true pose
in a global localization, and the cloud stays on a wrong place. The conditional is flat over a
place's region and scores only what the words say: it tells which place, not where in it.
With ``epsilon`` > 0 the heard words may also be misrecognized ones that say nothing of the
place (:func:`~spcoa_jax.concepts.likelihood.log_p_O_given_x`), which bounds what one name can
take from any particle. Both change only the likelihood that line 7 of Algorithm 2 multiplies
in; ``conditional=False, epsilon=0`` is the paper's eq. 23 as printed. Both are traced values
(:class:`SpeechEvidence`), so a new ε reuses the compiled scan.

Beyond Algorithm 2, :func:`concept_proposal` (the proposal hook) also puts a fraction of the
particles where the name says the robot is, drawn from p(x | O_t, Θ) with a uniform heading,
each importance-weighted against the predicted belief (Mixture-MCL, Thrun et al. 2001), so the
filter still estimates the posterior. Reweighting alone cannot recover from a uniform start: the
scans of the first steps collapse the cloud onto one mode, often a wrong one, whose best
particles outscore those of the others by far more than a name adds; once no particle is left
near the true place, no reweighting brings one back. (History: docs/log.md.)
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import logsumexp
from jax.tree_util import Partial

from spcoa_jax.concepts.hyper import Theta
from spcoa_jax.concepts.likelihood import log_p_O_given_x, log_p_x_given_O, sample_x_given_O
from spcoa_jax.localize.mcl import Proposal, predicted_log_density
from spcoa_jax.localize.presets import CONCEPT_MCL
from spcoa_jax.robot.grid import OccupancyGrid, free_mask
from spcoa_jax.speech.reading import SYLLABLE_MARK, syllable_feature_counts, text_syllables
from spcoa_jax.speech.syllables import kana_to_syllables, syllables_to_romaji


class Utterances(NamedTuple):
    """Per-step data of the hook: heard [T] bool, O [T, V] bag of words (zeros when silent).

    ``gate [T]`` (optional) is a schedule shared by a vmapped batch of runs that hear at
    different steps: a step any run hears at (heard implies gate). The hooks branch on it,
    not on the batched ``heard``, so their ``lax.cond`` stays a branch under ``vmap`` and the
    steps where no run hears cost nothing; ``heard`` then masks each run's own term.
    """

    heard: jnp.ndarray
    O: jnp.ndarray
    gate: jnp.ndarray | None = None


def _when_heard(data_t: Utterances, heard_value, silent_value):
    """``heard_value()`` at a step with speech, ``silent_value()`` elsewhere, as a ``lax.cond``
    on the (unbatched) gate when there is one."""
    if data_t.gate is None:
        return jax.lax.cond(data_t.heard, heard_value, silent_value)
    masked = lambda: jax.tree.map(lambda h, s: jnp.where(data_t.heard, h, s),
                                  heard_value(), silent_value())
    return jax.lax.cond(data_t.gate, masked, silent_value)


def known_word_counts(sentence: str, vocab: tuple[str, ...], syllables=None) -> np.ndarray:
    """O_{t,B} [V] of a recognized sentence (words separated by spaces) over the learned
    vocabulary. Words are matched as written (kana vocabularies from transcripts) or through
    their romaji (vocabularies discovered from lattices); unknown words are not in the robot's
    dictionary and are dropped, as the paper's recognizer with the learned words would. A
    vocabulary with syllable features (``#ki``) counts the heard ``syllables`` there too (by
    default the sentence's own)."""
    index = {w: j for j, w in enumerate(vocab)}
    O = np.zeros(len(vocab), np.float32)
    for word in sentence.split():
        j = index.get(word)
        if j is None:
            j = index.get(syllables_to_romaji(kana_to_syllables(word)))
        if j is not None:
            O[j] += 1
    if any(v.startswith(SYLLABLE_MARK) for v in vocab):
        heard = text_syllables(sentence) if syllables is None else syllables
        O += syllable_feature_counts(heard, vocab)
    return O


def utterances(steps: int, heard_steps, sentences, vocab, word_weights=None,
               syllables=None) -> Utterances:
    """The hook's data for sentences heard at ``heard_steps`` of a ``steps``-long stream (with
    each one's heard ``syllables`` for a vocabulary of syllable features).

    ``word_weights [V]`` scales each word's count as the concepts were learned with it (the
    mutual-information word weighting of ``spcoa learn``).
    """
    O = np.zeros((steps, len(vocab)), np.float32)
    heard = np.zeros(steps, bool)
    syllables = [None] * len(sentences) if syllables is None else syllables
    for step, sentence, heard_syllables in zip(np.asarray(heard_steps), sentences, syllables):
        O[step] += known_word_counts(sentence, vocab, heard_syllables)
        heard[step] = True
    if word_weights is not None:
        O = O * np.asarray(word_weights, np.float32)[None, :]
    return Utterances(jnp.asarray(heard), jnp.asarray(O))


class SpeechEvidence(NamedTuple):
    """The hook's parameters: Θ; ε [] the probability that a heard utterance carries no place
    information (misrecognized, :func:`~spcoa_jax.concepts.likelihood.log_p_O_given_x`);
    conditional [] bool: p(O_t | x, Θ) proper instead of eq. 23's p(O_t, x | Θ)."""

    theta: Theta
    epsilon: jnp.ndarray
    conditional: jnp.ndarray


def speech_evidence(theta: Theta, epsilon=CONCEPT_MCL.speech.epsilon,
                    conditional=True) -> SpeechEvidence:
    """The hook's parameters from Θ and the two options (floats or traced arrays; defaults: the
    conditional, the preset's ε)."""
    return SpeechEvidence(theta, jnp.asarray(epsilon, jnp.float32), jnp.asarray(conditional, bool))


def concept_log_likelihood(params: SpeechEvidence, data_t: Utterances, x):
    """The MCL hook (pass ``Partial(concept_log_likelihood, speech_evidence(theta, ...))`` as
    ``extra``): log p(O_t | x_t, Θ) (eq. 23, conditional or joint, robust with ε) at steps with
    speech, 0 elsewhere. A ``lax.cond``, so silent steps cost nothing (under ``vmap`` only while
    its predicate, ``heard`` or the shared ``gate``, is not batched: a batched one turns it into
    a select)."""
    return _when_heard(
        data_t,
        lambda: log_p_O_given_x(params.theta, data_t.O, x[:, :2], params.conditional,
                                params.epsilon),
        lambda: jnp.zeros(x.shape[0], jnp.float32))


class ConceptProposal(NamedTuple):
    """The proposal hook's parameters: Θ, the largest fraction of particles replaced at an
    utterance, and the predicted belief's defensive part: δ (``lost``), the probability that
    the filter has lost the robot, which is then anywhere in free space with density
    ``log_anywhere`` (−log of the free area × 2π)."""

    theta: Theta
    fraction: jnp.ndarray
    lost: jnp.ndarray = 0.0
    log_anywhere: jnp.ndarray = 0.0


def proposal_params(theta: Theta, fraction: float, grid: OccupancyGrid,
                    lost: float = CONCEPT_MCL.proposal.lost) -> ConceptProposal:
    """:class:`ConceptProposal` on the map ``grid`` (its free cells make the uniform part)."""
    area = jnp.sum(free_mask(grid)) * jnp.asarray(grid.resolution, jnp.float32) ** 2
    return ConceptProposal(theta, jnp.asarray(fraction, jnp.float32),
                           jnp.asarray(lost, jnp.float32),
                           -jnp.log(jnp.maximum(area, 1e-12) * 2.0 * jnp.pi))


def concept_proposal(params: ConceptProposal, data_t: Utterances, key, x, log_w):
    """The MCL proposal hook (pass ``Partial(concept_proposal, ConceptProposal(...))`` as
    ``propose`` and the utterances as ``propose_data``): at a step with speech, poses whose position is drawn
    from p(x | O_t, Θ) and heading uniform, to replace ``fraction · (1 - a)`` of the particles,
    with importance weights bel⁻(x_j) / q(x_j): bel⁻ the kernel density of the moved cloud
    (:func:`~spcoa_jax.localize.mcl.predicted_log_density`) mixed with δ of a uniform over the
    free poses (a filter can have lost the robot: without that part no weight ever brings a
    captured cloud back), q = p(x | O_t, Θ) / 2π the draws' own.

    a = min(1, E_bel[p(O_t, x | Θ)] / E_fresh[p(O_t, x | Θ)]) is how well the current cloud
    explains the utterance next to the name's own positions (the fresh draws): 0 for a cloud
    that sits elsewhere, which gets the whole fraction; about 1 for one already where the name
    says, which keeps its particles, so a robot that is tracked well is left alone, as augmented
    MCL leaves it alone while w_fast ≥ w_slow.
    """
    def fresh():
        k_xy, k_yaw = jax.random.split(key)
        num = x.shape[0]
        theta, O_t = params.theta, data_t.O
        xy = sample_x_given_O(k_xy, theta, O_t, num).astype(x.dtype)
        yaw = jax.random.uniform(k_yaw, (num, 1), x.dtype, minval=-jnp.pi, maxval=jnp.pi)
        log_cloud = logsumexp(log_w + log_p_O_given_x(theta, O_t, x[:, :2]))
        log_fresh = logsumexp(log_p_O_given_x(theta, O_t, xy)) - jnp.log(jnp.float32(num))
        agreement = jnp.exp(jnp.minimum(log_cloud - log_fresh, 0.0))
        rate = jnp.asarray(params.fraction, x.dtype) * (1.0 - agreement)
        poses = jnp.concatenate([xy, yaw], axis=1)
        log_q = log_p_x_given_O(theta, O_t, xy) - jnp.log(2.0 * jnp.pi)
        log_bel = jnp.logaddexp(jnp.log1p(-params.lost) + predicted_log_density(x, log_w, poses),
                                jnp.log(params.lost) + params.log_anywhere)
        return Proposal(poses, log_bel - log_q, rate)

    # silent steps replace nothing and cost nothing (a cond, as in concept_log_likelihood)
    return _when_heard(data_t, fresh, lambda: Proposal(x, log_w, jnp.zeros((), x.dtype)))


def concept_hooks(evidence: SpeechEvidence | None, spoken: Utterances | None,
                  fraction: float = 0.0, grid: OccupancyGrid | None = None) -> dict:
    """:func:`~spcoa_jax.localize.mcl.mcl`'s hook keywords for concept-aided MCL (none with
    ``evidence`` None): the speech likelihood :func:`concept_log_likelihood` of the utterances
    ``spoken`` and, with ``fraction`` > 0, the proposal :func:`concept_proposal` on the map
    ``grid``."""
    if evidence is None:
        return {}
    hooks = dict(extra=Partial(concept_log_likelihood, evidence), extra_data=spoken)
    if fraction > 0:
        if grid is None:
            raise ValueError("the concept proposal needs the map (grid) for its uniform part")
        hooks.update(propose=Partial(concept_proposal,
                                     proposal_params(evidence.theta, fraction, grid)),
                     propose_data=spoken)
    return hooks
