"""Going where the words say: SpCoNavi's planner over the learned spatial concepts.

- :mod:`costmap`: the planning grid and the cost of a step, from the localizer's map.
- :mod:`viterbi`: the exact most probable path of T steps (max-product in JAX).
- :mod:`astar`: A* to the single most probable goal cell, the cheap method.
- :mod:`plan`: a command's goal density p(x | S, Θ) and its path.
- :mod:`evaluate`: every true place name of a dataset from a few starts.
- :mod:`store`: a plan's folder for ``spcoa plot``.

The functions named like their modules (``viterbi``, ``astar``, ``evaluate``) are imported from
those modules (``spcoa_jax.viterbi`` and ``spcoa_jax.evaluate`` at the top level).
"""

from spcoa_jax._exports import exports

_all, __getattr__, __dir__ = exports(__name__, {
    "spcoa_jax.navigate.costmap": ["CostSettings", "NavGrid", "nav_grid", "coarsen"],
    "spcoa_jax.navigate.viterbi": ["Paths", "MOVES", "move_log_weights"],
    "spcoa_jax.navigate.plan": ["Plan", "plan_paths", "goal_log_density"],
})
__all__ = _all
