"""The experiment layer: a TOML config names what to run (:mod:`.config`), the pipeline runs
one trial of the paper's method as functions (:mod:`.pipeline`) on teaching data from a
dataset or a generated world (:mod:`.teaching`), fitting and scoring the concepts as
``spcoa learn`` does (:mod:`.learning`), the runner sweeps trials × conditions into a
resumable result folder (:mod:`.runner`) whose summary decides the claims trial by trial
(:mod:`.paired`), and :mod:`.scale` shards the batched work over
devices and hosts (its docstring says how to launch several hosts).

    from spcoa_jax import load_config, run_experiment
    summary = run_experiment(load_config("configs/room.toml", ["gibbs.chains=8"]), "out/room")
"""

from spcoa_jax._exports import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "spcoa_jax.experiments.config": ["Config", "load_config"],
    "spcoa_jax.experiments.learning": ["model_spec", "learn_seeds"],
    "spcoa_jax.experiments.paired": ["paired_difference", "paired_table"],
    "spcoa_jax.experiments.runner": ["run_experiment"],
    "spcoa_jax.experiments.teaching": ["Teaching", "dataset_teaching", "world_teaching"],
})
