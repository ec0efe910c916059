"""spcoa-jax: SpCoA (Taniguchi, Taniguchi & Inamura, IEEE TCDS 2016) in JAX.

The public names, from loading data to running an experiment (docs/api.md). They are imported
on first use (:mod:`spcoa_jax._exports`), so ``import spcoa_jax`` and ``spcoa --help`` stay
light.
"""

from spcoa_jax._exports import exports
from spcoa_jax.errors import SpcoaError

__version__ = "0.1.0"

_all, __getattr__, __dir__ = exports(__name__, {
    # data: datasets, explicit files, maps, built-in worlds
    "spcoa_jax.world": ["SpCoData", "load_spcodataset", "load_teaching_files", "read_ros_map",
                        "write_ros_map", "make_trial", "make_test_trial"],
    "spcoa_jax.robot": ["OccupancyGrid", "RangeSensor", "OdometryNoise", "likelihood_field",
                        "build_map"],
    # real robots' laser logs: CARMEN and ROS bags
    "spcoa_jax.logs": ["LaserLog", "read_log", "split_log"],
    # localization (the test run itself is spcoa_jax.localize.localize: here the name is the
    # subpackage's)
    "spcoa_jax.localize": ["Problem", "world_problem", "data_problem", "trial_problem", "stack",
                           "MCLConfig", "MCLTrace", "Particles", "mcl", "particles_at",
                           "particles_uniform", "speech_evidence", "utterances"],
    # speech: recognition, lattices, word discovery
    "spcoa_jax.speech": ["recognize", "read_lattice_folder", "segment", "Segmentation",
                         "Corpus", "transcript_corpus", "heard_corpus"],
    # spatial concepts
    "spcoa_jax.concepts": ["Hyper", "HyperPrior", "ModelSpec", "Theta", "FitResult", "fit",
                           "fit_dpm", "selected_state",
                           "concepts_used", "log_p_O_given_x", "save_theta", "load_theta"],
    # navigation to a spoken place name
    "spcoa_jax.navigate.costmap": ["nav_grid"],
    "spcoa_jax.navigate.plan": ["plan_paths"],
    "spcoa_jax.navigate.viterbi": ["viterbi"],
    "spcoa_jax.navigate.evaluate": ["evaluate"],
    "spcoa_jax.metrics": ["ari", "par_batch", "name_par", "localization_error", "ear"],
    # experiments
    "spcoa_jax.experiments": ["Teaching", "dataset_teaching", "world_teaching", "load_config",
                              "run_experiment"],
})
__all__ = ["SpcoaError", *_all]
