"""One trial of a built-in world: map, recorded stream, teaching events and sentences.

Everything is generated from one seed, so a sweep can make any number of independent trials.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from spcoa_jax.robot.grid import OccupancyGrid
from spcoa_jax.robot.motion import OdometryNoise, make_noise
from spcoa_jax.robot.sensor import BeamParams, RangeSensor, beam_params, make_sensor, ray_caster
from spcoa_jax.world import layouts
from spcoa_jax.world.simulate import simulate_stream
from spcoa_jax.world.stream import Stream

WORLDS = {"room": layouts.room, "floor": layouts.floor}

# A front range sensor like the paper's robot: a wide fan, short enough range that distant
# walls are often out of reach (which is what makes global localization hard).
DEFAULT_SENSOR = dict(beams=64, fov=float(np.deg2rad(120.0)), max_range=4.0)
DEFAULT_ODOMETRY_NOISE = (0.05, 0.01, 0.05, 0.01)
DEFAULT_SCAN_NOISE = dict(z_hit=0.9, z_short=0.04, z_max=0.02, z_rand=0.04, sigma_hit=0.03,
                          lambda_short=1.0)


class Trial(NamedTuple):
    """A generated run.

    stream: what the robot recorded (u, z) and the true poses; teach_steps [N] index it.
    teach_place [N], teach_name [N]: the place and name (index into ``world.names``) taught.
    sentences: N hiragana sentences (words separated by spaces) spoken at the teaching steps.
    labels [N]: the ground-truth concept of each teaching (one per place group sharing a name).
    """

    world: layouts.World
    grid: OccupancyGrid
    sensor: RangeSensor
    odometry_noise: OdometryNoise
    stream: Stream
    teach_steps: np.ndarray
    teach_place: np.ndarray
    teach_name: np.ndarray
    sentences: tuple[str, ...]
    labels: np.ndarray


def concept_labels(world: layouts.World, teach_place: np.ndarray) -> np.ndarray:
    """Ground-truth spatial concepts: places that share a name are one concept (the paper's
    SIGVerseV2 labels treat both table places as one, and both kitchen names as one)."""
    parent = list(range(len(world.place_names)))

    def find(p):
        while parent[p] != p:
            p = parent[p]
        return p

    owner = {}
    for p, names in enumerate(world.place_names):
        for name in names:
            if name in owner:
                parent[find(p)] = find(owner[name])
            owner.setdefault(name, p)
    roots = [find(p) for p in range(len(parent))]
    relabel = {r: i for i, r in enumerate(dict.fromkeys(roots))}
    return np.array([relabel[roots[p]] for p in teach_place], np.int32)


def make_trial(world_name: str, seed: int, sensor: RangeSensor | None = None,
               odometry_noise: OdometryNoise | None = None,
               scan_noise: BeamParams | None = None) -> Trial:
    """Generate trial ``seed`` of the built-in world ``world_name`` ('room' or 'floor'): the
    teaching run, N teachings each with a Table II sentence."""
    k_world, k_route, k_path, k_stream, k_words = jax.random.split(jax.random.key(seed), 5)
    world = _world(world_name, k_world)
    route = world.route(k_route)
    return _generate(world, route, k_path, k_stream, sensor, odometry_noise, scan_noise,
                     lambda names: layouts.teaching_sentences(k_words, names))


def make_test_trial(world_name: str, seed: int, trial: int, sensor: RangeSensor | None = None,
                    odometry_noise: OdometryNoise | None = None,
                    scan_noise: BeamParams | None = None) -> Trial:
    """The localization test run of world ``seed`` (the paper's §V-C): one visit to each
    (place, name) pair, hearing the held-out phrase ("ここ わ ** だ よ") there.

    The robot starts where the first visit is taught, so it hears a name a few steps after a
    uniform start (started at the room's centre, global MCL with 1,000 particles settled on one
    mode within ~5 steps, in 7 of 10 trials a wrong one, long before the first name). The world,
    the route and the utterance positions depend on ``seed`` only, so they are the same in
    every ``trial``; the trial draws the odometry and scan noise.
    """
    k_world, k_route, k_path, k_stream, _ = jax.random.split(jax.random.key(seed), 5)
    world = _world(world_name, k_world)
    k_route, k_path = jax.random.fold_in(k_route, 1), jax.random.fold_in(k_path, 1)
    visits = sum(len(names) for names in world.place_names)
    # the route's draws (visit order, teaching positions) do not depend on the start, so the
    # second call keeps them and only re-plans the legs from the first teaching position
    first = world.route(k_route, visits)
    start = first.waypoints[first.teach_waypoint[0]]
    world = world._replace(start=np.array([start[0], start[1], world.start[2]], np.float32))
    route = world.route(k_route, visits)
    return _generate(world, route, k_path, jax.random.fold_in(k_stream, 1 + trial), sensor,
                     odometry_noise, scan_noise,
                     lambda names: [layouts.held_out_sentence(n) for n in names])


def _world(world_name: str, key) -> layouts.World:
    if world_name not in WORLDS:
        raise ValueError(f"unknown world {world_name!r}; expected one of {sorted(WORLDS)}")
    return WORLDS[world_name](key)


def _generate(world, route, k_path, k_stream, sensor, odometry_noise, scan_noise,
              sentences_of) -> Trial:
    sensor = make_sensor(**DEFAULT_SENSOR) if sensor is None else sensor
    odometry_noise = make_noise(*DEFAULT_ODOMETRY_NOISE) if odometry_noise is None else odometry_noise
    scan_noise = beam_params(**DEFAULT_SCAN_NOISE) if scan_noise is None else scan_noise
    poses, teach_steps, teach_place, teach_name = layouts.trajectory(k_path, world, route)
    stream = simulate_stream(k_stream, ray_caster(world.grid), sensor, jnp.asarray(poses[0]),
                             jnp.asarray(poses[1:]), odometry_noise, scan_noise)
    # poses[0] is the start (x0); stream step s is poses[s + 1].
    steps = np.maximum(np.asarray(teach_steps) - 1, 0).astype(np.int32)
    sentences = tuple(sentences_of([world.names_kana[n] for n in teach_name]))
    return Trial(world, world.grid, sensor, odometry_noise, stream, steps,
                 np.asarray(teach_place), np.asarray(teach_name), sentences,
                 concept_labels(world, np.asarray(teach_place)))
