"""Localization: MCL as one ``lax.scan`` with the fixed-lag smoother in its carry, the
localization problem of a built-in world or a recorded stream, and concept-aided MCL (the
paper's Algorithm 2 with p(O_t | x_t, Θ))."""

from spcoa_jax.localize.concept_mcl import SpeechEvidence, Utterances, speech_evidence, utterances
from spcoa_jax.localize.mcl import MCLConfig, MCLTrace, Particles, mcl, particles_at, particles_uniform
from spcoa_jax.localize.problem import (Problem, arrays_only, data_problem, stack, trial_problem,
                                        tuned, world_problem, world_test_problem)
from spcoa_jax.localize.run import localize

__all__ = ["MCLConfig", "MCLTrace", "Particles", "Problem", "SpeechEvidence", "Utterances",
           "arrays_only", "data_problem", "localize", "mcl", "particles_at", "particles_uniform",
           "speech_evidence", "stack", "trial_problem", "tuned", "utterances", "world_problem",
           "world_test_problem"]
