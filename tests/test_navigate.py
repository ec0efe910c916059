"""Navigation to a spoken place name: the Viterbi planner against brute-force enumeration of
every path and against A*, the grid it plans on, and the command end to end on a hand-made Θ
and map whose answer is known."""

from __future__ import annotations

import itertools
import json

import jax.numpy as jnp
import numpy as np
import pytest

from spcoa_jax.cli import main as spcoa
from spcoa_jax.concepts.hyper import Hyper, Theta
from spcoa_jax.concepts.store import save_theta
from spcoa_jax.navigate.astar import astar
from spcoa_jax.navigate.costmap import CostSettings, NavGrid, coarsen, nav_grid
from spcoa_jax.navigate.evaluate import evaluate, in_region
from spcoa_jax.navigate.plan import auto_horizon, plan_paths
from spcoa_jax.navigate.viterbi import MOVES, forward, move_log_weights, viterbi_jit
from spcoa_jax.robot.grid import hop_counts, make_grid
from spcoa_jax.speech.lattice import chain
from spcoa_jax.speech.openfst import write_openfst
from spcoa_jax.speech.reading import text_syllables
from spcoa_jax.world.ros_map import write_ros_map


def _nav(free: np.ndarray, resolution: float = 1.0, travel: float = 1.0, seed: int = 0) -> NavGrid:
    """A planning grid with random inflation factors ≥ 1, so costs differ cell by cell."""
    inflate = 1.0 + np.random.default_rng(seed).random(free.shape).astype(np.float32)
    return NavGrid(free, inflate, resolution, np.zeros(3), travel)


def _maze(h: int, w: int, seed: int, density: float = 0.2) -> np.ndarray:
    free = np.random.default_rng(seed).random((h, w)) > density
    free[0, 0] = True
    return free


def _path_score(nav, log_move, log_goal, cells, connectivity):
    """Σ of the step log-weights along ``cells`` plus the goal term: −inf for an illegal step."""
    moves = MOVES[connectivity]
    total = 0.0
    for a, b in zip(cells[:-1], cells[1:]):
        d = (int(b[0] - a[0]), int(b[1] - a[1]))
        if d not in moves:
            return -np.inf
        total += float(log_move[moves.index(d), b[0], b[1]])
    return total + float(log_goal[cells[-1][0], cells[-1][1]])


@pytest.mark.parametrize("connectivity", [4, 8])
def test_viterbi_is_the_best_of_every_path_enumerated(connectivity):
    free = np.array([[1, 1, 1, 1], [1, 0, 1, 1], [1, 1, 0, 1]], bool)
    nav = _nav(free, seed=connectivity)
    log_move = move_log_weights(nav, connectivity)
    rng = np.random.default_rng(3)
    log_goal = np.where(free, rng.normal(0, 2, free.shape), -np.inf).astype(np.float32)
    start, T = (0, 0), 3
    best, h, w = -np.inf, *free.shape
    for seq in itertools.product(range(len(MOVES[connectivity])), repeat=T):
        cells = [start]
        for m in seq:
            cells.append((cells[-1][0] + MOVES[connectivity][m][0],
                          cells[-1][1] + MOVES[connectivity][m][1]))
        if all(0 <= r < h and 0 <= c < w for r, c in cells):
            best = max(best, _path_score(nav, log_move, log_goal, cells, connectivity))
    paths = viterbi_jit(jnp.asarray(log_move), jnp.asarray(start), jnp.asarray(log_goal[None]),
                        T, connectivity)
    cells = np.asarray(paths.cells[0])
    assert tuple(cells[0]) == start and len(cells) == T + 1
    assert float(paths.score[0]) == pytest.approx(best, rel=1e-5, abs=1e-5)
    assert _path_score(nav, log_move, log_goal, cells, connectivity) == pytest.approx(best, abs=1e-5)


def test_diagonal_steps_never_cut_an_obstacle_corner():
    free = np.array([[1, 0], [0, 1]], bool)
    log_move = move_log_weights(_nav(free), 8)
    assert np.isneginf(log_move[MOVES[8].index((1, 1)), 1, 1])   # (0,0) -> (1,1) is closed
    goal = np.full((1, 2, 2), -np.inf, np.float32)
    goal[0, 1, 1] = 0.0
    paths = viterbi_jit(jnp.asarray(log_move), jnp.asarray((0, 0)), jnp.asarray(goal), 4, 8)
    assert np.isneginf(float(paths.score[0]))


@pytest.mark.parametrize("seed", range(4))
def test_viterbi_with_one_goal_cell_costs_what_astar_costs_and_stays_in_free_cells(seed):
    free = _maze(12, 15, seed)
    nav = _nav(free, resolution=0.1, travel=2.0, seed=seed)
    log_move = move_log_weights(nav, 8)
    # goal density on one cell, where the two objectives meet; goals the start can reach
    m_T, _ = forward(jnp.asarray(log_move), jnp.asarray((0, 0)), free.size, 8)
    reach = [tuple(c) for c in np.argwhere(np.isfinite(np.asarray(m_T)))]
    assert len(reach) >= 20
    rng = np.random.default_rng(seed)
    for goal in [reach[i] for i in rng.choice(len(reach), 3, replace=False)]:
        cells_a, cost_a = astar(nav, log_move, (0, 0), goal)
        log_goal = np.full((1,) + free.shape, -np.inf, np.float32)
        log_goal[0][goal] = 0.0
        paths = viterbi_jit(jnp.asarray(log_move), jnp.asarray((0, 0)), jnp.asarray(log_goal),
                            free.size, 8)
        cells_v = np.asarray(paths.cells[0])
        assert float(paths.cost[0]) == pytest.approx(cost_a, rel=1e-4)
        assert float(paths.score[0]) == pytest.approx(-cost_a, rel=1e-4)
        for cells in (cells_a, cells_v):
            assert free[cells[:, 0], cells[:, 1]].all()
            assert np.abs(np.diff(cells, axis=0)).max() <= 1
        assert tuple(cells_v[-1]) == goal and tuple(cells_a[-1]) == goal


def test_coarsening_keeps_thin_walls_and_unknown_only_where_all_is():
    occ = np.zeros((10, 10), np.float32)
    occ[:, 4] = 1.0                      # a wall one fine cell thick
    unknown = np.zeros((10, 10), bool)
    unknown[8:, 8:] = True               # one coarse cell all unknown
    unknown[0, 9] = True                 # part of another
    coarse = coarsen(make_grid(occ, 0.05, (0.0, 0.0, 0.0), unknown), 0.1)
    assert coarse.shape == (5, 5) and float(coarse.resolution) == pytest.approx(0.1)
    assert (np.asarray(coarse.occupancy)[:, 2] == 1.0).all()
    assert np.asarray(coarse.unknown).sum() == 1 and bool(coarse.unknown[4, 4])


def test_inflation_rises_towards_obstacles():
    occ = np.zeros((7, 7), np.float32)
    occ[3, 3] = 1.0
    nav = nav_grid(make_grid(occ, 0.1), settings=CostSettings(1.0, 4.0, 0.5))
    assert not nav.free[3, 3]
    assert nav.inflate[3, 4] > nav.inflate[3, 6] > 1.0
    np.testing.assert_allclose(nav.inflate[3, 4], 1.0 + 4.0 * (1.0 - 0.1 / 0.5), rtol=1e-5)


# --- the command end to end on a known answer ---------------------------------------------

VOCAB = ("kiqchiN", "geNkaN", "koko")
PLACES = np.array([[1.0, 1.0], [3.0, 5.0]])


def _theta() -> Theta:
    """Two places: concept 0 says kiqchiN at (1, 1), concept 1 geNkaN at (3, 5)."""
    W = np.array([[0.8, 0.1, 0.1], [0.1, 0.8, 0.1]])
    phi = np.array([[0.999, 0.001], [0.001, 0.999]])
    return Theta(jnp.log(jnp.asarray(W, jnp.float32)), jnp.asarray(PLACES, jnp.float32),
                 jnp.asarray(np.stack([0.05 * np.eye(2)] * 2), jnp.float32),
                 jnp.log(jnp.asarray(phi, jnp.float32)), jnp.log(jnp.full(2, 0.5, jnp.float32)))


def _room():
    """4 m × 6 m at 0.1 m, walled, with a wall across y = 3 m open by a 0.8 m door at x ≈ 3.4 m."""
    occ = np.zeros((60, 40), np.float32)
    occ[[0, -1], :] = occ[:, [0, -1]] = 1.0
    occ[30, :30] = occ[30, 38:] = 1.0
    return make_grid(occ, 0.1)


@pytest.fixture(scope="module")
def planned():
    nav = nav_grid(_room())
    O = np.eye(3, dtype=np.float32)[:2]      # "kiqchiN", "geNkaN"
    return nav, {m: plan_paths(_theta(), VOCAB, nav, (3.0, 1.0), O, method=m)[0]
                 for m in ("viterbi", "astar")}


def test_the_automatic_horizon_reaches_every_free_cell():
    nav = nav_grid(_room())
    T = auto_horizon(nav, (2, 2))
    hops = hop_counts(nav.free, np.array([[2, 2]]))[0]
    assert T % 50 == 0 and T >= 1.5 * hops.max() and (hops[nav.free] >= 0).all()


def test_each_name_leads_to_its_place_through_the_door(planned):
    nav, plans = planned
    for method, (kitchen, entrance) in plans.items():
        assert kitchen.goal_concept == 0 and entrance.goal_concept == 1
        assert kitchen.name["romaji"] == "kiqchiN" and entrance.name["kana"] == "げんかん"
        assert np.hypot(*(kitchen.path[-1] - PLACES[0])) < 0.2, method
        assert np.hypot(*(entrance.path[-1] - PLACES[1])) < 0.2, method
        for plan in (kitchen, entrance):
            assert nav.free[plan.cells[:, 0], plan.cells[:, 1]].all()
            assert np.hypot(*(plan.path[0] - (3.0, 1.0))) < 0.1
        door = entrance.path[np.argmin(np.abs(entrance.path[:, 1] - 3.05))]
        assert 3.0 <= door[0] <= 3.8                      # it went through the door
        assert entrance.length_m >= np.hypot(*(PLACES[1] - (3.0, 1.0))) - 0.2


def test_viterbi_scores_at_least_what_astar_scores(planned):
    _, plans = planned
    for v, a in zip(plans["viterbi"], plans["astar"]):
        assert v.log_likelihood >= a.log_likelihood - 1e-4


def test_in_region_needs_the_nearest_teaching_position_and_the_radius():
    x, labels = np.array([[0.0, 0.0], [4.0, 0.0]]), np.array([0, 1])
    assert in_region((0.5, 0.0), 0, x, labels, radius=1.0)
    assert not in_region((2.5, 0.0), 0, x, labels, radius=3.0)   # nearer place 1
    assert not in_region((0.0, 1.5), 0, x, labels, radius=1.0)   # too far


def test_evaluate_reaches_every_written_name():
    nav = nav_grid(_room())
    x = np.concatenate([PLACES[0] + 0.2 * np.eye(2), PLACES[1] + 0.2 * np.eye(2)])
    out = evaluate(_theta(), VOCAB, nav, x, np.array([0, 0, 1, 1]), (("kiqchiN",), ("geNkaN",)),
                   starts=3, seed=1)
    assert out["in_region"] == 1.0 and out["paths"] == 6
    assert out["per_name"] == {"kiqchiN": 1.0, "geNkaN": 1.0}


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    root = tmp_path_factory.mktemp("navigate")
    save_theta(root / "theta", _theta(), VOCAB, Hyper(L=2, K=2))
    write_ros_map(_room(), root / "map.yaml")
    return root


def _navigate(capsys, saved, *args):
    rc = spcoa(["navigate", "--theta", str(saved / "theta"), "--map", str(saved / "map.yaml"),
                *args])
    out, err = capsys.readouterr()
    return rc, (json.loads(out) if rc == 0 else err)


def test_command_writes_the_plan_and_plot_draws_it(capsys, saved):
    rc, result = _navigate(capsys, saved, "--start", "3", "1", "--say", "ここ は きっちん",
                           "--out", str(saved / "plan"))
    assert rc == 0
    assert {"goal_concept", "name", "path", "length_m", "log_likelihood", "seconds"} <= set(result)
    assert result["goal_concept"] == 0 and result["name"]["romaji"] == "kiqchiN"
    assert result["words"] == ["koko", "kiqchiN"]
    assert np.hypot(*(np.array(result["path"][-1]) - PLACES[0])) < 0.2
    assert spcoa(["plot", str(saved / "plan")]) == 0
    assert (saved / "plan" / "figures" / "navigation.png").stat().st_size > 10_000


def test_command_reads_a_recognized_lattice(capsys, saved, tmp_path):
    write_openfst(tmp_path / "said.txt", chain(text_syllables("geNkaN")))
    rc, result = _navigate(capsys, saved, "--start", "3", "1", "--lattice",
                           str(tmp_path / "said.txt"), "--method", "astar")
    assert rc == 0 and result["goal_concept"] == 1 and result["method"] == "astar"


def test_a_start_in_a_wall_is_a_clear_error(capsys, saved):
    rc, err = _navigate(capsys, saved, "--start", "1", "3.05", "--say", "kiqchiN")
    assert rc == 2 and "not in free space" in err and "(1.00, 3.05)" in err
