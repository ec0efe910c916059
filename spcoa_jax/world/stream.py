"""A robot's recorded run: what MCL consumes and what worlds and loaders produce."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp


class Stream(NamedTuple):
    """One run of T steps.

    u: float32 [T, 3], odometry increments (delta_rot1, delta_trans, delta_rot2) from step t-1 to t
       (Probabilistic Robotics table 5.6 applied to the odometry poses x̄_{t-1}, x̄_t).
    z: float32 [T, B], range readings in metres (max range = no return).
    x_true: float32 [T, 3], true poses (x, y, yaw); the pose *after* applying u[t].
    x0: float32 [3], the true pose before u[0].
    """

    u: jnp.ndarray
    z: jnp.ndarray
    x_true: jnp.ndarray
    x0: jnp.ndarray
