"""A plan's folder, what ``spcoa navigate --out`` writes and ``spcoa plot`` draws:
``navigation.json`` (the command's JSON) and ``navigation.npz`` (the planning grid, the path,
the goal density and the goal concept's position distributions)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from spcoa_jax.atomic import save_npz_atomic, write_atomic
from spcoa_jax.concepts.hyper import Theta
from spcoa_jax.navigate.costmap import NavGrid
from spcoa_jax.navigate.plan import Plan

NAVIGATION_NPZ = "navigation.npz"
NAVIGATION_JSON = "navigation.json"


def save_navigation(folder, nav: NavGrid, theta: Theta, plan: Plan, result: dict) -> None:
    """Write the plan; the goal concept's distributions are those with φ_lk above 1 %."""
    folder = Path(folder)
    phi = np.exp(np.asarray(theta.log_phi[plan.goal_concept]))
    k = np.flatnonzero(phi > 0.01)
    save_npz_atomic(folder / NAVIGATION_NPZ, free=nav.free, resolution=np.float32(nav.resolution),
                    origin=np.asarray(nav.origin, np.float32), path=plan.path.astype(np.float32),
                    log_goal=plan.log_goal.astype(np.float32), mu=np.asarray(theta.mu)[k],
                    Sigma=np.asarray(theta.Sigma)[k], phi=phi[k].astype(np.float32))
    write_atomic(folder / NAVIGATION_JSON, json.dumps(result, ensure_ascii=False).encode())
