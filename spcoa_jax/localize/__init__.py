"""Localization: MCL as one ``lax.scan`` with the fixed-lag smoother in its carry, the
localization problem of a built-in world or a recorded stream, and concept-aided MCL (the
paper's Algorithm 2 with p(O_t | x_t, Θ))."""

from spcoa_jax._exports import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "spcoa_jax.localize.concept_mcl": ["SpeechEvidence", "Utterances", "speech_evidence",
                                       "utterances"],
    "spcoa_jax.localize.mcl": ["MCLConfig", "MCLTrace", "Particles", "mcl", "particles_at",
                               "particles_uniform"],
    "spcoa_jax.localize.problem": ["Problem", "arrays_only", "data_problem", "stack",
                                   "trial_problem", "tuned", "world_problem", "world_test_problem"],
    "spcoa_jax.localize.run": ["localize"],
})
