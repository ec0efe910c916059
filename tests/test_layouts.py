"""Built-in worlds: topology, names, free-space placement, routes, trajectories, sentences."""

import collections
import csv

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spcoa_jax.robot.grid import distance_field, free_mask, world_to_cell
from spcoa_jax.world.layouts import (
    KANA,
    PHRASES,
    TEST_PHRASE,
    floor,
    held_out_sentence,
    room,
    teaching_sentences,
    trajectory,
)


@pytest.fixture(scope="module")
def worlds():
    out = {}
    for make, seed in ((room, 0), (floor, 0)):
        world = make(seed)
        route = world.route(jax.random.key(1))
        out[make.__name__] = (world, route, trajectory(jax.random.key(2), world, route))
    return out


def _is_free(world, xy):
    rc = np.asarray(world_to_cell(world.grid, jnp.asarray(xy, jnp.float32)))
    h, w = world.grid.shape
    assert ((rc >= 0) & (rc < [h, w])).all()
    return np.asarray(free_mask(world.grid))[rc[..., 0], rc[..., 1]]


def _clearance(world, xy):
    rc = np.asarray(world_to_cell(world.grid, jnp.asarray(xy, jnp.float32)))
    return np.asarray(distance_field(world.grid, max_dist=None))[rc[..., 0], rc[..., 1]]


def test_room_topology_and_names(worlds):
    world = worlds["room"][0]
    assert world.grid.shape == (212, 112) and float(world.grid.resolution) == pytest.approx(0.05)
    assert not np.asarray(world.grid.unknown).any()
    assert len(world.place_xy) == 8 == len(world.place_radius) == len(world.place_names)
    assert sum(len(n) for n in world.place_names) == 9 and len(world.names) == 8
    assert set(world.names) == {"geNkaN", "teeburunoatari", "hoNdana", "sofaamae", "kiqchiN",
                                "daidokoro", "gomibako", "terebimae"}
    assert ("kiqchiN", "daidokoro") in world.place_names
    assert world.place_names.count(("teeburunoatari",)) == 2
    assert world.n_teachings == 90
    assert world.names_kana[world.names.index("kiqchiN")] == "きっちん"
    assert world.place_names_kana[world.place_names.index(("kiqchiN", "daidokoro"))] == (
        "きっちん", "だいどころ")


def test_floor_topology_and_names(worlds):
    world = worlds["floor"][0]
    assert float(world.grid.resolution) == pytest.approx(0.1)
    assert world.grid.shape == (210, 310)  # 20 m x 30 m and a 0.5 m solid margin
    assert len(world.place_xy) == 19 and len(world.names) == 16 and world.n_teachings == 100
    per_name = collections.Counter(n for names in world.place_names for n in names)
    assert sum(c > 1 for c in per_name.values()) >= 2      # names at several places
    assert sum(len(n) == 2 for n in world.place_names) >= 2  # places with two names
    assert per_name["gomibako"] == 3


def test_room_places_follow_sigverse(worlds, sigverse_path):
    """Each place is within 0.35 m of SIGVerseV2's mean teaching position (shifted to metres)."""
    codes = {"ge": "geNkaN", "hd": "hoNdana", "sf": "sofaamae", "kt": "kiqchiN",
             "dd": "daidokoro", "go": "gomibako", "tv": "terebimae"}
    with open(sigverse_path / "test000_HTW.csv") as f:
        htw = [row[0] for row in csv.reader(f)]
    xy = np.loadtxt(sigverse_path / "Data_position_X_To.csv", delimiter=",")[:, 1:3]
    xy = (xy + [250.0, 500.0]) / 100.0
    world = worlds["room"][0]
    for code, name in codes.items():
        p = next(k for k, names in enumerate(world.place_names) if name in names)
        mean = xy[[c == code for c in htw]].mean(0)
        assert np.linalg.norm(world.place_xy[p] - mean) < 0.35, (name, world.place_xy[p], mean)
    tables = [k for k, n in enumerate(world.place_names) if n == ("teeburunoatari",)]
    for code in ("teb", "tew"):
        mean = xy[[c == code for c in htw]].mean(0)
        assert min(np.linalg.norm(world.place_xy[tables] - mean, axis=1)) < 0.35


@pytest.mark.parametrize("name", ["room", "floor"])
def test_places_route_and_trajectory_stay_free(worlds, name):
    world, route, (x, steps, place, said) = worlds[name]
    assert _is_free(world, world.place_xy).all()
    assert _is_free(world, route.waypoints).all()
    # Every route segment, sampled every 1 cm, keeps clear of occupied cells.
    a, b = route.waypoints[:-1], route.waypoints[1:]
    t = np.linspace(0, 1, 1 + int(np.ceil(np.linalg.norm(b - a, axis=1).max() / 0.01)))
    dense = a[:, None] + (b - a)[:, None] * t[None, :, None]
    assert _is_free(world, dense.reshape(-1, 2)).all()
    assert _clearance(world, dense.reshape(-1, 2)).min() >= world.clearance - float(
        world.grid.resolution)
    assert _is_free(world, x[:, :2]).all()
    # Small steps, and a differential drive: turn in place or drive straight, never both.
    dxy = np.linalg.norm(np.diff(x[:, :2], axis=0), axis=1)
    dyaw = np.abs((np.diff(x[:, 2]) + np.pi) % (2 * np.pi) - np.pi)
    assert dxy.max() <= 0.1 + 1e-5 and dyaw.max() <= 0.2 + 1e-5
    assert not ((dxy > 1e-6) & (dyaw > 1e-6)).any()
    heading = np.arctan2(*np.diff(x[:, :2], axis=0)[:, ::-1].T)
    moving = dxy > 1e-6
    assert np.allclose(np.cos(heading - x[1:, 2])[moving], 1.0, atol=1e-4)
    pi = np.float32(np.pi)  # the float32 range [-pi, pi)
    assert (x[:, 2] >= -pi).all() and (x[:, 2] < pi).all()
    np.testing.assert_allclose(x[0], world.start, atol=1e-6)
    # Teaching events: N of them, the robot standing still at the teaching waypoint.
    n = world.n_teachings
    assert steps.shape == place.shape == said.shape == (n,)
    assert (np.diff(steps) > 0).all()
    np.testing.assert_allclose(x[steps, :2], route.waypoints[route.teach_waypoint], atol=1e-5)
    np.testing.assert_array_equal(x[steps - 1], x[steps])
    np.testing.assert_array_equal(x[steps + 1], x[steps])
    np.testing.assert_array_equal(place, route.teach_place)
    np.testing.assert_array_equal(said, route.teach_name)
    for p, k in zip(place, said):
        assert world.names[k] in world.place_names[p]
    # Spread evenly over (place, name) pairs; positions near their place.
    pairs = collections.Counter(zip(place.tolist(), said.tolist()))
    assert len(pairs) == sum(len(names) for names in world.place_names)
    assert max(pairs.values()) - min(pairs.values()) <= 1
    offsets = np.linalg.norm(x[steps, :2] - world.place_xy[place], axis=1)
    assert (offsets < 4 * world.place_radius[place]).all()
    assert np.median(offsets / world.place_radius[place]) > 0.5  # truly spread, not at the centre


def test_room_teaching_counts_match_sigverse(worlds):
    _, route, _ = worlds["room"]
    assert set(collections.Counter(zip(route.teach_place.tolist(),
                                       route.teach_name.tolist())).values()) == {10}


def test_seeds(worlds):
    base = worlds["room"][0]
    same = room(0)
    for a, b in zip(base.grid, same.grid):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(base.place_xy, same.place_xy)
    other = room(jax.random.key(7))
    np.testing.assert_array_equal(other.place_xy, room(jax.random.key(7)).place_xy)
    assert not np.array_equal(np.asarray(base.grid.occupancy), np.asarray(other.grid.occupancy))
    assert not np.allclose(base.place_xy, other.place_xy)
    assert np.abs(base.place_xy - other.place_xy).max() <= 2 * 0.1 + 1e-6  # jitter, not topology
    assert other.place_names == base.place_names
    r1, r2 = base.route(jax.random.key(1)), base.route(jax.random.key(1))
    for a, b in zip(r1, r2):
        np.testing.assert_array_equal(a, b)
    r3 = base.route(jax.random.key(3), n_teachings=20)
    assert len(r3.teach_place) == 20
    assert not np.array_equal(r1.teach_place[:20], r3.teach_place)
    x1 = trajectory(jax.random.key(2), base, r1)[0]
    np.testing.assert_array_equal(x1, worlds["room"][2][0])


def test_kana_are_julius_syllables(julius_path):
    with open(julius_path / "syllables_web000.htkdic", encoding="utf-8-sig") as f:
        syllables = {line.split()[0].split(":")[0] for line in f if line.strip()}
    for romaji, kana in KANA.items():
        k = 0
        while k < len(kana):  # greedy: two-kana syllables (きゃ, ふぁ) first
            step = 2 if kana[k:k + 2] in syllables else 1
            assert kana[k:k + step] in syllables, (romaji, kana, kana[k:k + step])
            k += step


def test_sentences_follow_sigverse(sigverse_path, worlds):
    with open(sigverse_path / "Data_words_jp.csv", encoding="utf-8") as f:
        data = [line.strip() for line in f if line.strip()]
    world = worlds["room"][0]
    used = collections.defaultdict(set)
    for sentence in data:
        hits = [(name, i) for name in world.names_kana for i, phrase in enumerate(PHRASES)
                if phrase.replace("**", name) == sentence]
        assert len(hits) == 1, sentence
        used[hits[0][0]].add(hits[0][1])
    assert set(used) == set(world.names_kana)
    assert all(len(v) == 10 for v in used.values())
    assert TEST_PHRASE not in PHRASES


def test_teaching_sentences():
    names = ["ごみばこ"] * 25 + ["といれ"] * 3
    out = teaching_sentences(jax.random.key(0), names)
    assert len(out) == 28
    phrase_of = {p.replace("**", n): (n, p) for n in set(names) for p in PHRASES}
    got = [phrase_of[s] for s in out]
    assert [n for n, _ in got] == names
    counts = collections.Counter(p for n, p in got if n == "ごみばこ")
    assert set(counts) == set(PHRASES) and max(counts.values()) - min(counts.values()) <= 1
    assert len({p for n, p in got if n == "といれ"}) == 3
    assert out == teaching_sentences(jax.random.key(0), names)
    assert out != teaching_sentences(jax.random.key(1), names)
    assert held_out_sentence("きっちん") == "ここ わ きっちん だ よ"
