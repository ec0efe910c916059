"""Spatial concepts (paper §III-A/C/D): Θ, the Gibbs sweeps (blocked or collapsed) over many
chains, the DPM baseline, the online particle filter, and p(O_t | x_t, Θ) for concept-aided
localization."""

# Imported at once, not on first use (spcoa_jax._exports): ``fit`` names a function and a
# submodule, and a lazy lookup would find the submodule the import system bound here.

from spcoa_jax.concepts.dpm import dpm_spec, fit_dpm
from spcoa_jax.concepts.fit import FitResult, ModelSpec, concepts_used, fit, selected_state
from spcoa_jax.concepts.gibbs import GibbsState, init_state, run_chain, sweep
from spcoa_jax.concepts.hyper import Hyper, Theta, log_joint_collapsed, sample_prior
from spcoa_jax.concepts.hyperprior import FIXED, HyperPrior
from spcoa_jax.concepts.likelihood import best_word, log_likelihood, log_p_O_given_x, token_log_W
from spcoa_jax.concepts.online import ONLINE_HYPER, OnlineResult, OnlineSettings, learn_online
from spcoa_jax.concepts.store import load_theta, save_theta
from spcoa_jax.concepts.words import mi_word_weights

__all__ = ["FIXED", "FitResult", "GibbsState", "Hyper", "HyperPrior", "ModelSpec", "Theta",
           "ONLINE_HYPER", "OnlineResult", "OnlineSettings",
           "best_word", "concepts_used", "dpm_spec", "fit", "fit_dpm", "init_state", "learn_online",
           "load_theta", "log_joint_collapsed", "log_likelihood", "log_p_O_given_x", "mi_word_weights",
           "run_chain", "sample_prior", "save_theta",
           "selected_state", "sweep", "token_log_W"]
