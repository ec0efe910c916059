"""The two built-in worlds: the paper's simulated room (Experiment I) and an office floor (II).

A world is drawn from a seed: the seed jitters the furniture (and the teaching places that sit
in front of it), never the topology. ``World.route`` draws the teaching positions around each
place and the order of the visits, and plans a collision-free polyline through them;
``trajectory`` turns that polyline into the true poses of a differential-drive robot that turns
in place, drives straight and stops at each teaching event; ``teaching_sentences`` builds the
utterances from the paper's Table II phrases.

Everything here is host-side generation (numpy): it runs once per trial, not in a hot loop.

Kana follow SIGVerseV2's ``Data_words_jp.csv``, i.e. what the recogniser hears, one kana per
syllable of the 115-syllable Julius dictionary: a long vowel repeats its vowel (teeburu =
てえぶる, not てーぶる; the dictionary has no ー) and the topic particle is written わ.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from spcoa_jax.errors import SpcoaError
from spcoa_jax.host_rng import host_rng
from spcoa_jax.robot.grid import (
    STEPS8,
    OccupancyGrid,
    distance_field,
    free_mask,
    hop_counts,
    make_grid,
)

KANA = {
    # Experiment I (SIGVerseV2)
    "geNkaN": "げんかん", "teeburunoatari": "てえぶるのあたり", "hoNdana": "ほんだな",
    "sofaamae": "そふぁあまえ", "kiqchiN": "きっちん", "daidokoro": "だいどころ",
    "gomibako": "ごみばこ", "terebimae": "てれびまえ",
    # Experiment II (office floor)
    "taniguchikeN": "たにぐちけん", "shimadakeN": "しまだけん", "kitanokeN": "きたのけん",
    "nishidakeN": "にしだけん", "kaigishitsu": "かいぎしつ", "toire": "といれ",
    "kaidaNmae": "かいだんまえ", "watarirooka": "わたりろおか", "jimushitsu": "じむしつ",
    "kaNrishitsu": "かんりしつ", "erebeetaamae": "えれべえたあまえ", "robii": "ろびい",
    "uketsuke": "うけつけ", "jihaNki": "じはんき", "puriNtaa": "ぷりんたあ",
}
"""Romaji (the paper's spelling: N = ん, q = っ, long vowels doubled) to hiragana."""

PHRASES = ("** だ よ", "** です", "ここ が **", "ここ わ ** です", "** に き まし た",
           "** わ こちら です", "こちら が ** に なり ます", "この ばしょ が ** だ よ",
           "この ばしょ の なまえ わ **", "ここ の なまえ わ ** だ よ")
"""The 10 teaching phrases of the paper's Table II; ``**`` is the place name."""

TEST_PHRASE = "ここ わ ** だ よ"
"""The phrase held out of learning and spoken at test time (Section V-E, Fig. 12)."""


class Route(NamedTuple):
    """A collision-free tour through the teaching positions.

    waypoints: float32 [M, 2], polyline corners; waypoints[0] is the world's start; every
      segment keeps the world's clearance from obstacles (to within one cell).
    teach_waypoint: int32 [N], the waypoint at which each teaching utterance is spoken.
    teach_place: int32 [N], the place taught there (index into ``World.place_xy``).
    teach_name: int32 [N], the name uttered (index into ``World.names``).
    """

    waypoints: np.ndarray
    teach_waypoint: np.ndarray
    teach_place: np.ndarray
    teach_name: np.ndarray


class World(NamedTuple):
    """A built-in world.

    grid: the occupancy grid (all cells known).
    place_xy: float32 [P, 2], centre of each teaching place (metres).
    place_radius: float32 [P], std of the teaching positions around the centre (metres).
    place_names: per place, the romaji names taught there.
    place_names_kana: the same names in hiragana.
    names, names_kana: the distinct names, in order of first appearance (``teach_name`` indexes).
    start: float32 [3], the robot's start pose.
    clearance: metres kept between the robot's centre and any occupied cell.
    n_teachings: the paper's number of teaching utterances for this world.
    """

    grid: OccupancyGrid
    place_xy: np.ndarray
    place_radius: np.ndarray
    place_names: tuple[tuple[str, ...], ...]
    place_names_kana: tuple[tuple[str, ...], ...]
    names: tuple[str, ...]
    names_kana: tuple[str, ...]
    start: np.ndarray
    clearance: float
    n_teachings: int

    def route(self, key, n_teachings: int | None = None) -> Route:
        """Teaching events in random order with a planned path through their positions.

        The N events are spread as evenly as possible over the (place, name) pairs (so a place
        with two names hears each of them about equally often), shuffled, and each gets a
        position drawn from N(place, radius^2) among the cells the robot can reach.
        """
        return _route(host_rng(key), self, self.n_teachings if n_teachings is None else n_teachings)


# ----------------------------------------------------------------------------------------------
# Layout description and rasterisation


class _Group(NamedTuple):
    """Furniture that moves together under jitter, and the places in front of it."""

    rects: tuple[tuple[float, float, float, float], ...]  # (x0, y0, x1, y1), metres
    places: tuple[tuple[tuple[float, float], float, tuple[str, ...]], ...] = ()


class _Layout(NamedTuple):
    size: tuple[float, float]  # interior (width x, height y); outside it is solid
    resolution: float
    margin: float
    walls: tuple[tuple[float, float, float, float], ...]
    doors: tuple[tuple[float, float, float, float], ...]  # carved out of the walls
    groups: tuple[_Group, ...]
    jitter: float
    clearance: float
    start: tuple[float, float, float]
    n_teachings: int


def _fill(occ, layout, rect, value):
    """Set the cells whose centres lie inside ``rect`` (world metres)."""
    x0, y0, x1, y1 = rect
    res, m = layout.resolution, layout.margin
    c0, c1 = (math.ceil((v + m) / res - 0.5) for v in (x0, x1))
    r0, r1 = (math.ceil((v + m) / res - 0.5) for v in (y0, y1))
    occ[max(r0, 0):max(r1, 0), max(c0, 0):max(c1, 0)] = value


def _build(layout: _Layout, rng: np.random.Generator) -> World:
    w, h = layout.size
    res, m = layout.resolution, layout.margin
    shape = (round((h + 2 * m) / res), round((w + 2 * m) / res))
    occ = np.ones(shape, np.float32)
    _fill(occ, layout, (0.0, 0.0, w, h), 0.0)
    for rect in layout.walls:
        _fill(occ, layout, rect, 1.0)
    for rect in layout.doors:
        _fill(occ, layout, rect, 0.0)
    place_xy, radius, names = [], [], []
    for group in layout.groups:
        shift = rng.uniform(-layout.jitter, layout.jitter, 2)
        for x0, y0, x1, y1 in group.rects:
            _fill(occ, layout, (x0 + shift[0], y0 + shift[1], x1 + shift[0], y1 + shift[1]), 1.0)
        for xy, r, place_names in group.places:
            place_xy.append(np.asarray(xy) + shift)
            radius.append(r)
            names.append(place_names)
    grid = make_grid(occ, res, origin=(-m, -m, 0.0))
    distinct = tuple(dict.fromkeys(n for place in names for n in place))
    world = World(grid, np.asarray(place_xy, np.float32), np.asarray(radius, np.float32),
                  tuple(names), tuple(tuple(KANA[n] for n in p) for p in names), distinct,
                  tuple(KANA[n] for n in distinct), np.asarray(layout.start, np.float32),
                  layout.clearance, layout.n_teachings)
    _check_reachable(world)
    return world


# ----------------------------------------------------------------------------------------------
# The two worlds

_ROOM = _Layout(
    size=(5.0, 10.0), resolution=0.05, margin=0.3, walls=(), doors=(), jitter=0.1,
    clearance=0.2, start=(2.5, 5.5, 0.0), n_teachings=90,
    groups=(
        _Group(((4.6, 1.3, 5.0, 2.0),), (((4.1, 0.8), 0.25, ("geNkaN",)),)),           # shoe rack
        _Group(((2.2, 3.4, 3.6, 4.2), (2.4, 4.3, 2.8, 4.6), (3.0, 4.3, 3.4, 4.6)),      # dining
               (((2.9, 2.9), 0.3, ("teeburunoatari",)),)),
        _Group(((2.6, 6.6, 3.3, 7.7),), (((2.15, 7.2), 0.3, ("teeburunoatari",)),)),    # low table
        _Group(((4.6, 4.4, 5.0, 5.4),), (((4.0, 4.9), 0.25, ("hoNdana",)),)),           # bookshelf
        _Group(((4.4, 7.4, 5.0, 9.4), (4.5, 9.5, 5.0, 10.0)),                          # sofa
               (((3.8, 8.0), 0.25, ("sofaamae",)),)),
        _Group(((0.0, 0.6, 0.6, 2.8), (0.6, 0.0, 1.5, 0.5)),                           # kitchen
               (((1.25, 1.8), 0.3, ("kiqchiN", "daidokoro")),)),
        _Group(((0.0, 4.3, 0.4, 4.6), (0.0, 4.7, 0.4, 5.0), (0.0, 5.1, 0.4, 5.4),       # trash
                (0.0, 3.4, 0.5, 3.9)), (((0.85, 4.85), 0.25, ("gomibako",)),)),
        _Group(((0.0, 7.2, 0.5, 8.6),), (((1.2, 7.9), 0.3, ("terebimae",)),)),          # TV
    ))

_T = 0.1  # half wall thickness on the floor
_FLOOR = _Layout(
    size=(30.0, 20.0), resolution=0.1, margin=0.5, jitter=0.15, clearance=0.25,
    start=(8.0, 10.0, 0.0), n_teachings=100,
    walls=((0.0, 9 - _T, 30.0, 9 + _T), (0.0, 11 - _T, 30.0, 11 + _T))
    + tuple((x - _T, 11.0, x + _T, 20.0) for x in (6.0, 12.0, 19.0, 23.0))
    + tuple((x - _T, 0.0, x + _T, 9.0) for x in (8.0, 13.0, 15.0, 17.0, 22.0, 26.0)),
    doors=tuple((x0, 11 - 2 * _T, x1, 11 + 2 * _T) for x0, x1 in (
        (4.2, 5.4), (10.2, 11.4), (13.0, 14.2), (17.4, 18.6), (20.4, 21.6), (24.0, 28.0)))
    + tuple((x0, 9 - 2 * _T, x1, 9 + 2 * _T) for x0, x1 in (
        (5.8, 7.0), (9.0, 10.2), (13.4, 14.6), (15.0 + _T, 17.0 - _T), (18.0, 19.2),
        (22.8, 24.0), (26.6, 29.4))),
    groups=(
        _Group(((0.0, 9.1, 1.8, 10.9),), (((2.8, 10.0), 0.35, ("kaidaNmae",)),)),       # stairs W
        _Group(((0.5, 19.2, 5.5, 20.0), (1.5, 14.5, 4.5, 16.0), (0.0, 17.8, 0.6, 18.6)),
               (((3.0, 13.3), 0.35, ("taniguchikeN",)), ((1.3, 18.2), 0.3, ("puriNtaa",)))),
        _Group(((6.5, 16.5, 11.5, 17.5), (6.1, 19.2, 11.9, 20.0)),
               (((9.0, 14.0), 0.35, ("shimadakeN",)),)),
        _Group(((13.5, 14.5, 17.5, 17.0),), (((15.5, 13.3), 0.35, ("kaigishitsu",)),)),
        _Group(((19.1, 16.5, 22.9, 20.0),), (((21.0, 13.5), 0.3, ("toire",)),)),
        _Group(((27.5, 14.0, 30.0, 20.0),), (((26.4, 16.5), 0.35, ("kaidaNmae",)),)),   # stairs E
        _Group(((23.0, 18.6, 25.4, 20.0),), (((24.2, 17.3), 0.3, ("erebeetaamae",)),)),
        _Group(((0.0, 0.0, 7.9, 0.8), (2.0, 3.5, 6.0, 5.0)),
               (((4.0, 6.8), 0.35, ("kitanokeN",)),)),
        _Group(((8.1, 0.0, 12.9, 0.8), (9.0, 3.0, 12.0, 4.5)),
               (((10.5, 6.5), 0.35, ("nishidakeN",)),)),
        _Group(((13.1, 0.0, 14.9, 3.5),), (((14.0, 6.0), 0.3, ("toire",)),)),
        _Group((), (((16.0, 3.0), 0.35, ("watarirooka",)),)),
        _Group(((17.1, 0.0, 21.9, 1.0), (18.0, 3.5, 21.0, 5.0)),
               (((19.5, 6.8), 0.35, ("jimushitsu", "kaNrishitsu")),)),
        _Group(((25.0, 6.0, 25.9, 8.0),), (((24.2, 7.0), 0.3, ("jihaNki",)),)),
        _Group(((22.1, 0.0, 25.9, 0.7), (22.1, 2.0, 22.6, 2.5)),
               (((23.2, 2.3), 0.3, ("gomibako",)),)),
        _Group(((28.5, 2.5, 30.0, 6.0), (26.1, 0.0, 28.0, 0.8)),
               (((27.6, 4.2), 0.35, ("robii", "uketsuke")),)),
        _Group(((29.4, 7.6, 30.0, 8.2),), (((28.8, 7.9), 0.3, ("gomibako",)),)),
        _Group(((11.6, 9.1, 12.0, 9.5),), (((11.8, 10.2), 0.3, ("gomibako",)),)),
        _Group(((19.6, 10.4, 20.4, 10.9),), (((20.0, 9.7), 0.3, ("puriNtaa",)),)),
    ))


def room(key_or_seed=0) -> World:
    """The simulated room of Experiment I (Fig. 3, SIGVerseV2): 5 m x 10 m at 0.05 m cells.

    8 places, 9 (place, name) pairs, 8 distinct names: two tables both ``teeburunoatari``, the
    kitchen both ``kiqchiN`` and ``daidokoro``. Places follow SIGVerseV2's teaching positions
    (its x, y in cm shifted by (250, 500) cm); N = 90 teachings.
    """
    return _build(_ROOM, host_rng(key_or_seed))


def floor(key_or_seed=0) -> World:
    """An office floor like Experiment II: 30 m x 20 m at 0.1 m cells, 11 rooms off a corridor.

    19 places, 16 names: ``gomibako`` at three places, ``toire``, ``kaidaNmae`` and
    ``puriNtaa`` at two each; the office and the lobby have two names each. N = 100 teachings.
    """
    return _build(_FLOOR, host_rng(key_or_seed))


# ----------------------------------------------------------------------------------------------
# Planning: breadth-first wavefronts from the places, then line-of-sight shortcuts



class _Planner(NamedTuple):
    traversable: np.ndarray  # [H, W] bool: free and at least ``clearance`` from obstacles
    hops: np.ndarray         # [P, H, W] int32: 8-connected steps to each place (-1: unreachable)
    origin: np.ndarray
    resolution: float


def _planner(world: World) -> _Planner:
    grid = world.grid
    res = float(grid.resolution)
    clear = np.asarray(distance_field(grid, max_dist=None)) >= world.clearance
    trav = np.asarray(free_mask(grid)) & clear
    origin = np.asarray(grid.origin[:2], np.float64)
    rc = _cells(origin, res, world.place_xy)
    if not trav[rc[:, 0], rc[:, 1]].all():
        bad = np.nonzero(~trav[rc[:, 0], rc[:, 1]])[0].tolist()
        raise SpcoaError(f"places {bad} lie within {world.clearance} m of an obstacle",
                         key="place_xy")
    return _Planner(trav, hop_counts(trav, rc), origin, res)


def _cells(origin, res, xy):
    return np.floor((np.asarray(xy, np.float64)[..., ::-1] - origin[::-1]) / res).astype(np.int64)


def _descend(hops: np.ndarray, rc) -> list[tuple[int, int]]:
    """Cells from ``rc`` down the wavefront to its source (hop count 0)."""
    h, w = hops.shape
    r, c = int(rc[0]), int(rc[1])
    path = [(r, c)]
    while hops[r, c] > 0:
        target = hops[r, c] - 1
        for dr, dc in STEPS8:
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w and hops[rr, cc] == target and (
                    hops[r + dr, c] >= 0 and hops[r, c + dc] >= 0):
                r, c = rr, cc
                break
        path.append((r, c))
    return path


def _clear(planner: _Planner, a: np.ndarray, bs: np.ndarray) -> np.ndarray:
    """Whether each segment a -> bs[k] stays in traversable cells (sampled every res / 4)."""
    length = np.linalg.norm(bs - a, axis=-1).max(initial=0.0)
    t = np.linspace(0.0, 1.0, max(2, math.ceil(4 * length / planner.resolution) + 1))
    pts = a + (bs[:, None, :] - a) * t[None, :, None]
    rc = _cells(planner.origin, planner.resolution, pts)
    h, w = planner.traversable.shape
    inside = (rc[..., 0] >= 0) & (rc[..., 0] < h) & (rc[..., 1] >= 0) & (rc[..., 1] < w)
    ok = planner.traversable[np.clip(rc[..., 0], 0, h - 1), np.clip(rc[..., 1], 0, w - 1)]
    return (ok & inside).all(axis=1)


def _shortcut(planner: _Planner, pts: np.ndarray, window: int = 48) -> np.ndarray:
    """Greedy string pulling: from each corner, go straight to the last point in sight."""
    out, i = [pts[0]], 0
    while i < len(pts) - 1:
        j = i + 1
        while True:
            ahead = pts[j + 1:j + 1 + window]
            seen = _clear(planner, pts[i], ahead) if len(ahead) else np.zeros(0, bool)
            run = int(np.argmin(seen)) if not seen.all() else len(seen)
            j += run
            if run < len(ahead) or len(ahead) == 0:
                break
        out.append(pts[j])
        i = j
    return np.asarray(out)


def _leg(planner: _Planner, a: np.ndarray, b: np.ndarray, place: int) -> np.ndarray:
    """Polyline a -> b (b near ``place``) via the place's wavefront, shortcut; excludes a."""
    hops = planner.hops[place]
    ca, cb = _cells(planner.origin, planner.resolution, np.stack([a, b]))
    cells = _descend(hops, ca) + _descend(hops, cb)[::-1][1:]
    centres = planner.origin + (np.asarray(cells, np.float64)[:, ::-1] + 0.5) * planner.resolution
    return _shortcut(planner, np.vstack([a, centres, b]))[1:]


def _check_reachable(world: World) -> None:
    planner = _planner(world)
    start = _cells(planner.origin, planner.resolution, world.start[:2])
    cut = planner.hops[:, start[0], start[1]] < 0
    if cut.any():
        raise SpcoaError(f"places {np.nonzero(cut)[0].tolist()} cannot be reached from the start",
                         key="place_xy")


def _route(rng: np.random.Generator, world: World, n: int) -> Route:
    pairs = [(p, world.names.index(name))
             for p, names in enumerate(world.place_names) for name in names]
    counts = np.full(len(pairs), n // len(pairs))
    counts[rng.choice(len(pairs), n % len(pairs), replace=False)] += 1
    events = np.repeat(np.arange(len(pairs)), counts)[rng.permutation(n)]
    place = np.array([pairs[e][0] for e in events], np.int32)
    name = np.array([pairs[e][1] for e in events], np.int32)
    planner = _planner(world)
    goals = np.stack([_teaching_position(rng, planner, world, p) for p in place])
    waypoints = [world.start[:2].astype(np.float64)]
    teach_waypoint = np.empty(n, np.int32)
    for k in range(n):
        waypoints.extend(_leg(planner, waypoints[-1], goals[k], place[k]))
        teach_waypoint[k] = len(waypoints) - 1
    return Route(np.asarray(waypoints, np.float32), teach_waypoint, place, name)


def _teaching_position(rng, planner: _Planner, world: World, p: int) -> np.ndarray:
    """N(place, radius^2), kept to cells the robot can reach from the place."""
    hops = planner.hops[p]
    h, w = hops.shape
    while True:
        xy = world.place_xy[p] + world.place_radius[p] * rng.standard_normal((64, 2))
        rc = _cells(planner.origin, planner.resolution, xy)
        inside = (rc[:, 0] >= 0) & (rc[:, 0] < h) & (rc[:, 1] >= 0) & (rc[:, 1] < w)
        ok = np.zeros(len(xy), bool)
        ok[inside] = hops[rc[inside, 0], rc[inside, 1]] >= 0
        if ok.any():
            return xy[np.argmax(ok)]


# ----------------------------------------------------------------------------------------------
# Trajectory and sentences


def trajectory(key, world: World, route: Route, speed: float = 0.5, dt: float = 0.2,
               turn_rate: float = 1.0, pause: tuple[int, int] = (4, 10)):
    """True poses of a differential-drive robot that follows ``route``.

    At each waypoint it turns in place (at most ``turn_rate * dt`` rad a step), then drives
    straight (at most ``speed * dt`` m a step); at a teaching waypoint it stands still for a
    random number of steps in ``pause`` (inclusive) and the utterance is heard mid-pause.

    Returns ``(x_true [T, 3] float32, teach_steps [N] int32, teach_place [N], teach_name [N])``;
    ``x_true[0]`` is the start pose and ``teach_steps`` index ``x_true``.
    """
    rng = host_rng(key)
    step, turn = speed * dt, turn_rate * dt
    wp = np.asarray(route.waypoints, np.float64)
    teach_at = {int(w): k for k, w in enumerate(route.teach_waypoint)}
    yaw = float(world.start[2])
    chunks = [np.array([[wp[0, 0], wp[0, 1], yaw]])]
    size = 1
    teach_steps = np.empty(len(route.teach_waypoint), np.int32)
    for k in range(1, len(wp)):
        delta = wp[k] - wp[k - 1]
        length = float(np.hypot(*delta))
        if length > 0:
            heading = math.atan2(delta[1], delta[0])
            dyaw = (heading - yaw + math.pi) % (2 * math.pi) - math.pi
            n_turn = math.ceil(abs(dyaw) / turn)
            yaws = yaw + dyaw * np.arange(1, n_turn + 1) / n_turn
            n_drive = math.ceil(length / step)
            xy = wp[k - 1] + delta * (np.arange(1, n_drive + 1) / n_drive)[:, None]
            chunks.append(np.column_stack([np.tile(wp[k - 1], (n_turn, 1)), yaws]))
            chunks.append(np.column_stack([xy, np.full(n_drive, heading)]))
            size += n_turn + n_drive
            yaw = heading
        if k in teach_at:
            n_pause = int(rng.integers(pause[0], pause[1] + 1))
            chunks.append(np.tile([wp[k, 0], wp[k, 1], yaw], (n_pause, 1)))
            teach_steps[teach_at[k]] = size + n_pause // 2
            size += n_pause
    x = np.concatenate(chunks).astype(np.float32)
    # Wrap in float32, where [-pi, pi) is [f32(-pi), f32(pi)) (f32(pi) is above pi).
    pi = np.float32(np.pi)
    x[:, 2] = np.mod(x[:, 2] + pi, 2 * pi) - pi
    x[:, 2] = np.where(x[:, 2] >= pi, -pi, x[:, 2])
    return (x, teach_steps, np.asarray(route.teach_place, np.int32),
            np.asarray(route.teach_name, np.int32))


def teaching_sentences(key, names_kana) -> list[str]:
    """One hiragana sentence (space-separated words) per name, from the Table II phrases.

    Each distinct name cycles through shuffled copies of the 10 phrases, so a name taught ten
    times hears every phrase once, as in SIGVerseV2.
    """
    rng = host_rng(key)
    names_kana = list(names_kana)
    out = [""] * len(names_kana)
    for name in dict.fromkeys(names_kana):
        where = [k for k, n in enumerate(names_kana) if n == name]
        order = np.concatenate([rng.permutation(len(PHRASES))
                                for _ in range(-(-len(where) // len(PHRASES)))])
        for k, phrase in zip(where, order):
            out[k] = PHRASES[phrase].replace("**", name)
    return out


def held_out_sentence(name_kana: str) -> str:
    """The held-out test-time utterance for a place name."""
    return TEST_PHRASE.replace("**", name_kana)
