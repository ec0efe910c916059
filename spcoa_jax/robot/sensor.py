"""Planar range sensor: geometry, simulated scans, beam model and likelihood-field model."""

from __future__ import annotations

from typing import NamedTuple, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from kernels.distance import edt
from kernels.range_table import RangeTable, range_table
from kernels.raycast import cast_rays, pad_table
from spcoa_jax.robot.grid import OccupancyGrid, distance_field, free_mask, occupied_mask


class RangeSensor(NamedTuple):
    """Beam geometry of a planar range sensor.

    angles: float32 [B], beam directions relative to the robot's heading (rad, counter-clockwise).
    max_range: float32 [], readings at or beyond it mean "no return" (metres).
    offset: float32 [2], sensor position in the robot frame (metres, x forward, y left).
    """

    angles: jnp.ndarray
    max_range: jnp.ndarray
    offset: jnp.ndarray


def make_sensor(beams: int = 64, fov: float = jnp.pi, max_range: float = 8.0,
                offset=(0.0, 0.0)) -> RangeSensor:
    """Evenly spread beams over a field of view centred on the heading."""
    angles = jnp.linspace(-fov / 2, fov / 2, beams, dtype=jnp.float32)
    return RangeSensor(angles, jnp.float32(max_range), jnp.asarray(offset, jnp.float32))


def beam_directions(sensor: RangeSensor, x: jnp.ndarray):
    """World-frame ray starts [..., 2] and unit directions [..., B, 2] for poses ``x[..., 3]``."""
    c, s = jnp.cos(x[..., 2:3]), jnp.sin(x[..., 2:3])
    start = x[..., :2] + jnp.stack([c[..., 0] * sensor.offset[0] - s[..., 0] * sensor.offset[1],
                                    s[..., 0] * sensor.offset[0] + c[..., 0] * sensor.offset[1]], -1)
    ca, sa = jnp.cos(sensor.angles), jnp.sin(sensor.angles)
    # cos(θ+a), sin(θ+a) by the angle-sum identities: two products per beam, no trig per beam.
    direction = jnp.stack([c * ca - s * sa, s * ca + c * sa], -1)
    return start, direction


class SensorModel(Protocol):
    """The sensor model p(z_t | x_t) MCL weights particles with: a PyTree (its tables are traced
    by a jitted filter, so a new map or new parameters reuse the compiled scan), composed once,
    e.g. ``Tempered(BeamSkip(LikelihoodField(...)))``."""

    def log_likelihood(self, z: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
        """log p(z_t | x_t) [M] for one scan ``z [B]`` and particles ``x [M, 3]``."""
        ...


class BeliefSensorModel(SensorModel, Protocol):
    """A sensor model that decides per scan, under the predicted belief, which beams the map
    explains (:class:`DistanceFilter`); MCL calls it through :func:`scan_log_likelihood`."""

    def belief_log_likelihood(self, z: jnp.ndarray, x: jnp.ndarray,
                              log_w: jnp.ndarray) -> jnp.ndarray:
        """log p(z_t | x_t) [M] of particles ``x [M, 3]`` with normalized log-weights ``log_w``."""
        ...


# ----------------------------------------------------------------------------------------------
# Likelihood-field model (Probabilistic Robotics table 6.3)


class LikelihoodFieldParams(NamedTuple):
    """Mixture weights (normalized on use) and the endpoint noise σ_hit in metres."""

    z_hit: jnp.ndarray
    z_rand: jnp.ndarray
    z_max: jnp.ndarray
    sigma_hit: jnp.ndarray


def likelihood_field_params(z_hit=0.9, z_rand=0.05, z_max=0.05, sigma_hit=0.1) -> LikelihoodFieldParams:
    return LikelihoodFieldParams(*(jnp.float32(v) for v in (z_hit, z_rand, z_max, sigma_hit)))


class LikelihoodField(NamedTuple):
    """The likelihood-field model precomputed for one map: ``log_likelihood`` is all MCL calls.

    log_p_cell: [H+2, W+2] log(z_hit·N(d; 0, σ_hit) + z_rand/max_range) per cell (d = distance to
      the nearest obstacle), with the off-map border; a beam's cost is one gather and one add.
    """

    log_p_cell: jnp.ndarray
    origin_xy: jnp.ndarray
    inv_res: jnp.ndarray
    sensor: RangeSensor
    log_p_max: jnp.ndarray

    def log_likelihood(self, z: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
        """log p(z_t | x_t) for one scan ``z [B]`` and particles ``x [M, 3]`` → [M]."""
        return jnp.sum(self.beam_log_likelihood(z, x), axis=1)

    def beam_log_likelihood(self, z: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
        """Per-beam log p(z_tb | x_t) [M, B] (the terms :meth:`log_likelihood` sums)."""
        # Work in cell units with the scan folded into per-beam vectors (A_b, B_b) = z_b·(cos a_b,
        # sin a_b)/res, shared by all particles: an endpoint is then four multiply-adds, and the
        # [M, B] layout keeps the particle-major loop that XLA vectorizes (7x faster than [M,B,2]).
        sensor, inv = self.sensor, self.inv_res
        # The barrier keeps XLA from fusing the particles' producer (in MCL the motion model's
        # random draws) into the [M, B] loops below, where it would be recomputed for every
        # beam: a whole SIGVerseV2 MCL step (1,000 particles, 64 beams) 0.70 -> 0.55 ms, and
        # 6.4 -> 1.5 ms with beam skipping, whose two reductions over [M, B] fused worse.
        x = jax.lax.optimization_barrier(x)
        beam_a = z * inv * jnp.cos(sensor.angles)
        beam_b = z * inv * jnp.sin(sensor.angles)
        c, s = jnp.cos(x[:, 2]), jnp.sin(x[:, 2])
        # +1 skips the table's border; truncation is floor for the non-negative coordinates of
        # on-map points, and anything below 0 clips into the border anyway.
        ox = (x[:, 0] - self.origin_xy[0]) * inv + 1.0 + (c * sensor.offset[0] - s * sensor.offset[1]) * inv
        oy = (x[:, 1] - self.origin_xy[1]) * inv + 1.0 + (s * sensor.offset[0] + c * sensor.offset[1]) * inv
        ex = ox[:, None] + c[:, None] * beam_a[None] - s[:, None] * beam_b[None]
        ey = oy[:, None] + s[:, None] * beam_a[None] + c[:, None] * beam_b[None]
        h, w = self.log_p_cell.shape
        col = jnp.clip(ex.astype(jnp.int32), 0, w - 1)
        row = jnp.clip(ey.astype(jnp.int32), 0, h - 1)
        log_p = self.log_p_cell.reshape(-1)[row * w + col]
        is_max = z >= sensor.max_range
        return jnp.where(is_max[None, :], self.log_p_max, log_p)


class BeamSkip(NamedTuple):
    """The likelihood field with beam skipping (as ROS amcl's ``do_beamskip``), for maps that lack
    things the sensor sees (table tops, counters): a beam whose endpoint lies within
    ``skip_distance`` of a mapped obstacle for fewer than ``min_explained`` of the particles is
    taken to have hit something unmapped and is left out for every particle, instead of pulling
    the cloud to wherever the map happens to explain it. When more than ``max_skipped`` of the
    scan's returns would go, the filter is more likely lost than the map wrong, and every beam
    counts (amcl's ``beam_skip_error_threshold``), so skipping cannot lock in a wrong pose.

    near_log_p: [] the table's log-density at ``skip_distance``: an endpoint is near an obstacle
      when its lookup is at least this (the table falls with distance).
    """

    field: LikelihoodField
    near_log_p: jnp.ndarray
    min_explained: jnp.ndarray
    max_skipped: jnp.ndarray

    def log_likelihood(self, z: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
        """log p(z_t | x_t) [M] over the beams that are kept (max-range readings always are)."""
        # materialized once: it has two consumers, the per-beam vote and the per-particle sum
        log_p = jax.lax.optimization_barrier(self.field.beam_log_likelihood(z, x))
        returned = z < self.field.sensor.max_range
        explained = jnp.mean(log_p >= self.near_log_p, axis=0)
        skip = returned & (explained < self.min_explained)
        lost = jnp.sum(skip) > self.max_skipped * jnp.maximum(jnp.sum(returned), 1)
        keep = ~skip | lost
        return jnp.sum(jnp.where(keep[None, :], log_p, 0.0), axis=1)


class Tempered(NamedTuple):
    """p(z_t | x_t)^weight of any sensor model: a scan of B neighbouring beams, whose errors are
    correlated (the same unmapped object, the same heading error), carries the evidence of
    fewer independent beams than B, and scoring them as independent makes the weights
    overconfident; weight 1/k counts the scan as B/k beams."""

    model: SensorModel
    weight: jnp.ndarray

    def log_likelihood(self, z: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
        """weight · log p(z_t | x_t) [M]."""
        return self.weight * self.model.log_likelihood(z, x)

    def belief_log_likelihood(self, z: jnp.ndarray, x: jnp.ndarray, log_w: jnp.ndarray) -> jnp.ndarray:
        """weight · :func:`scan_log_likelihood` of the wrapped model [M]."""
        return self.weight * scan_log_likelihood(self.model, z, x, log_w)


class CoarseToFine(NamedTuple):
    """Two sensor models chosen per scan by how spread the predicted belief is: ``coarse`` (a
    wide likelihood field, weakly weighted) while the weighted spread of the particles'
    positions exceeds ``radius`` (m), ``fine`` once they have gathered. A global cloud weighted
    by the sharp field from the first scan collapses onto whichever wrong pose lines a few
    beams up with walls (a third of the global runs on the shared real logs); under the wide
    one the particles near the true pose score too and gather there, and the sharp field then
    tracks. The spread is the belief's, not any particle's, so the choice is one per scan."""

    coarse: SensorModel
    fine: SensorModel
    radius: jnp.ndarray

    def log_likelihood(self, z: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
        """log p(z_t | x_t) [M] under a uniform belief over ``x``."""
        return self.belief_log_likelihood(z, x, jnp.full(x.shape[0], -jnp.log(x.shape[0]), x.dtype))

    def belief_log_likelihood(self, z: jnp.ndarray, x: jnp.ndarray, log_w: jnp.ndarray) -> jnp.ndarray:
        """log p(z_t | x_t) [M] by the coarse or the fine model, as the belief ``log_w`` spreads."""
        w = jnp.exp(log_w)
        centred = x[:, :2] - w @ x[:, :2]
        spread = jnp.sqrt(w @ jnp.sum(centred * centred, axis=1))
        return jax.lax.cond(spread > self.radius,
                            lambda: scan_log_likelihood(self.coarse, z, x, log_w),
                            lambda: scan_log_likelihood(self.fine, z, x, log_w))


def scan_log_likelihood(model: SensorModel, z: jnp.ndarray, x: jnp.ndarray,
                        log_w: jnp.ndarray) -> jnp.ndarray:
    """log p(z_t | x_t) [M] as MCL weights particles ``x [M, 3]`` whose predicted normalized
    log-weights are ``log_w [M]``: a :class:`BeliefSensorModel` decides under them which beams
    count; every other model ignores the weights."""
    if hasattr(model, "belief_log_likelihood"):
        return model.belief_log_likelihood(z, x, log_w)
    return model.log_likelihood(z, x)


def beam_skip(field: LikelihoodField, params: LikelihoodFieldParams, skip_distance: float = 0.1,
              min_explained: float = 0.5, max_skipped: float = 0.9) -> BeamSkip:
    """Beam skipping over ``field`` (built with ``params``), amcl's defaults for the thresholds."""
    near, _ = likelihood_field_table(jnp.float32(skip_distance), params, field.sensor.max_range)
    return BeamSkip(field, near, jnp.float32(min_explained), jnp.float32(max_skipped))


def _normalized(*weights):
    total = sum(weights)
    return tuple(w / total for w in weights)


def likelihood_field_table(d: jnp.ndarray, params: LikelihoodFieldParams,
                           max_range) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Per-cell endpoint log-density from a (padded) distance table, and the log-probability
    of a max-range reading."""
    z_hit, z_rand, z_max = _normalized(params.z_hit, params.z_rand, params.z_max)
    log_hit = (jnp.log(z_hit) - 0.5 * (d / params.sigma_hit) ** 2
               - jnp.log(params.sigma_hit * jnp.sqrt(2 * jnp.pi)))
    log_p = jnp.logaddexp(log_hit, jnp.log(z_rand / max_range))
    return log_p.astype(jnp.float32), jnp.log(z_max)


def likelihood_field(grid: OccupancyGrid, sensor: RangeSensor,
                     params: LikelihoodFieldParams | None = None, supersample: int = 2,
                     max_dist: float = 2.0) -> LikelihoodField:
    """Build the likelihood-field model of ``grid``.

    Two departures from the textbook table, both because a beam ends on an obstacle's *face*:
    the distance is to the nearest obstacle boundary from both sides (an endpoint inside a wall
    scores by how deep it is, not as a perfect hit), and the table is ``supersample`` times
    finer than the map. The textbook field rewards pushing endpoints into walls, which biased
    tracking forward by 4.4 cm at 5 cm cells with clean scans (measured on the built-in room).
    """
    params = likelihood_field_params() if params is None else params
    distance = boundary_distance(grid, supersample, max_dist)
    log_p_cell, log_p_max = likelihood_field_table(distance, params, sensor.max_range)
    return LikelihoodField(log_p_cell, grid.origin[:2], supersample / grid.resolution, sensor,
                           log_p_max)


def boundary_distance(grid: OccupancyGrid, supersample: int = 2, max_dist: float = 2.0) -> jnp.ndarray:
    """The likelihood field's distance table [H·s+2, W·s+2] in metres: from each fine cell
    centre to the nearest obstacle boundary, from either side, capped at ``max_dist``, with the
    off-map border at ``max_dist`` (off-map endpoints are far from everything, as in amcl)."""
    occupied = jnp.repeat(jnp.repeat(occupied_mask(grid), supersample, 0), supersample, 1)
    to_boundary = jnp.where(occupied, edt(~occupied), edt(occupied))
    distance = jnp.minimum(to_boundary * (grid.resolution / supersample), max_dist)
    return pad_table(distance, max_dist)


# ----------------------------------------------------------------------------------------------
# Beam model (Probabilistic Robotics table 6.1) and simulated scans


class BeamParams(NamedTuple):
    """Mixture weights (normalized on use), σ_hit (m) and λ_short (1/m) of the beam model."""

    z_hit: jnp.ndarray
    z_short: jnp.ndarray
    z_max: jnp.ndarray
    z_rand: jnp.ndarray
    sigma_hit: jnp.ndarray
    lambda_short: jnp.ndarray


def beam_params(z_hit=0.85, z_short=0.05, z_max=0.05, z_rand=0.05, sigma_hit=0.05,
                lambda_short=0.5) -> BeamParams:
    return BeamParams(*(jnp.float32(v) for v in (z_hit, z_short, z_max, z_rand, sigma_hit,
                                                 lambda_short)))


OPEN_OUTSIDE = 1e4
"""Distance-field value of the off-map border: nothing out there reflects a beam."""


class RayCaster(NamedTuple):
    """A map prepared for ray casting: padded distance field (open space outside the map)."""

    dist_table: jnp.ndarray
    origin_xy: jnp.ndarray
    resolution: jnp.ndarray

    def expected_ranges(self, sensor: RangeSensor, x: jnp.ndarray) -> jnp.ndarray:
        """Noise-free ranges [..., B] seen from poses ``x[..., 3]``."""
        return _expected_ranges(self, sensor, x)


@jax.jit
def _expected_ranges(caster: RayCaster, sensor: RangeSensor, x: jnp.ndarray) -> jnp.ndarray:
    start, direction = beam_directions(sensor, x)
    start = jnp.broadcast_to(start[..., None, :], direction.shape)
    return cast_rays(caster.dist_table, caster.origin_xy, caster.resolution, start, direction,
                     sensor.max_range)


def ray_caster(grid: OccupancyGrid, distance: jnp.ndarray | None = None) -> RayCaster:
    distance = distance_field(grid) if distance is None else distance
    # Off the map is open space, as the likelihood field assumes: a ray leaving through a
    # doorway returns nothing rather than hitting the map's edge.
    return RayCaster(pad_table(distance, OPEN_OUTSIDE), grid.origin[:2], grid.resolution)


class RangeLookup(NamedTuple):
    """Expected ranges read from a ray-cast lookup table (:mod:`kernels.range_table`) instead of
    cast per particle: the ray starts at its cell's centre and its heading snaps to the nearest
    of the table's bins."""

    table: RangeTable

    def expected_ranges(self, sensor: RangeSensor, x: jnp.ndarray) -> jnp.ndarray:
        """Ranges [..., B] seen from poses ``x[..., 3]``, as :meth:`RayCaster.expected_ranges`."""
        start, _ = beam_directions(sensor, x)
        heading = x[..., 2:3] + sensor.angles
        return self.table.lookup(start[..., None, :], heading)


def range_lookup(grid: OccupancyGrid, sensor: RangeSensor, headings: int = 360) -> RangeLookup:
    """The lookup table of ``grid`` for ``sensor``'s max range, cast from the free cells (MCL's
    map prior keeps particles on them), in ``headings`` bins: 1° bins put a 2.5 m range's
    endpoint within 2.2 cm of the exact one across the ray."""
    caster = ray_caster(grid)
    return RangeLookup(range_table(caster.dist_table, caster.origin_xy, caster.resolution, headings,
                                   sensor.max_range, cells=np.asarray(free_mask(grid))))


def beam_log_density(z: jnp.ndarray, expected: jnp.ndarray, params: BeamParams, max_range):
    """Per-beam log p(z | z*) of the four-part beam mixture.

    Readings at ``max_range`` get the point mass: z_max, plus z_hit when nothing lies within
    range (z* = max range), because a beam with no obstacle to hit returns no echo. Otherwise
    p_hit is the Gaussian around z* truncated to [0, max_range).
    """
    z_hit, z_short, z_max, z_rand = _normalized(params.z_hit, params.z_short, params.z_max,
                                                params.z_rand)
    sigma, lam = params.sigma_hit, params.lambda_short
    no_echo = expected >= max_range
    mass = 0.5 * (jax.scipy.special.erf((max_range - expected) / (sigma * jnp.sqrt(2.0)))
                  - jax.scipy.special.erf(-expected / (sigma * jnp.sqrt(2.0))))
    log_hit = (-0.5 * ((z - expected) / sigma) ** 2 - jnp.log(sigma * jnp.sqrt(2 * jnp.pi))
               - jnp.log(jnp.maximum(mass, 1e-12)))
    log_hit = jnp.where(no_echo, -jnp.inf, log_hit)
    # p_short is exponential on [0, z*], normalized by 1 - exp(-λ z*).
    log_short = jnp.where(z <= expected,
                          jnp.log(lam) - lam * z - jnp.log(-jnp.expm1(-lam * jnp.maximum(expected, 1e-6))),
                          -jnp.inf)
    log_rand = -jnp.log(max_range)
    continuous = jnp.logaddexp(jnp.logaddexp(jnp.log(z_hit) + log_hit, jnp.log(z_short) + log_short),
                               jnp.log(z_rand) + log_rand)
    at_max = jnp.log(z_max + jnp.where(no_echo, z_hit, 0.0))
    return jnp.where(z >= max_range, at_max, continuous)


def sample_beam_model(key, expected: jnp.ndarray, params: BeamParams, max_range) -> jnp.ndarray:
    """Draw readings from the beam mixture around the noise-free ranges ``expected``."""
    k_part, k_hit, k_short, k_rand = jax.random.split(key, 4)
    weights = jnp.stack(_normalized(params.z_hit, params.z_short, params.z_max, params.z_rand))
    part = jax.random.categorical(k_part, jnp.log(weights), shape=expected.shape)
    hit = expected + params.sigma_hit * jax.random.truncated_normal(
        k_hit, -expected / params.sigma_hit, (max_range - expected) / params.sigma_hit,
        expected.shape)
    hit = jnp.where(expected >= max_range, max_range, jnp.minimum(hit, jnp.nextafter(max_range, 0.0)))
    # Exponential truncated to [0, z*] by inverting its CDF.
    v = jax.random.uniform(k_short, expected.shape)
    short = -jnp.log1p(-v * -jnp.expm1(-params.lambda_short * expected)) / params.lambda_short
    rand = jax.random.uniform(k_rand, expected.shape, maxval=max_range)
    z = jnp.choose(part, [hit, short, jnp.full_like(expected, max_range), rand], mode="clip")
    return jnp.clip(z, 0.0, max_range)


class BeamModel(NamedTuple):
    """The beam model on one map: ray casts every particle's beams (exact but costly)."""

    caster: RayCaster
    sensor: RangeSensor
    params: BeamParams

    def log_likelihood(self, z: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
        expected = self.caster.expected_ranges(self.sensor, x)
        return jnp.sum(beam_log_density(z, expected, self.params, self.sensor.max_range), -1)


# ----------------------------------------------------------------------------------------------
# Likelihood field with short readings


class ShortParams(NamedTuple):
    """z_short: [] weight of the short-reading component in (0, 1); lambda_short: [] its rate
    (1/m), Probabilistic Robotics eq. 6.7; range_bias: [] metres by which returns run past the
    mapped face (a map whose obstacles are drawn thicker than they are), added to z*."""

    z_short: jnp.ndarray
    lambda_short: jnp.ndarray
    range_bias: jnp.ndarray


def short_params(z_short=0.1, lambda_short=1.0, range_bias=0.0) -> ShortParams:
    return ShortParams(jnp.float32(z_short), jnp.float32(lambda_short), jnp.float32(range_bias))


def short_log_density(z: jnp.ndarray, expected: jnp.ndarray, lambda_short) -> jnp.ndarray:
    """log p_short(z | z*): the exponential on [0, z*] normalized by 1 - exp(-λ z*) (eq. 6.7);
    -inf beyond z* (and everywhere when z* = 0, a pose inside an obstacle)."""
    lam = lambda_short
    log_norm = jnp.log(-jnp.expm1(-lam * jnp.maximum(expected, 1e-6)))
    inside = (z <= expected) & (expected > 0)
    return jnp.where(inside, jnp.log(lam) - lam * z - log_norm, -jnp.inf)


class ShortReadings(NamedTuple):
    """The likelihood field mixed with the beam model's short readings, per beam
    (1 - z_short)·p_LF(z | x) + z_short·p_short(z | z*(x)).

    A map that lacks furniture the sensor sees (SIGVerseV2's sofa, TV stand, counter, table
    tops) makes readings shorter than the map's expected range z*. The likelihood field scores
    such a reading by where its endpoint lands, so a pose that puts it next to some mapped wall
    wins; the short component gives a reading before the first mapped obstacle along the beam
    density of its own, and none to one that passes through a mapped obstacle, the one case the
    likelihood field cannot tell apart from a hit. z* comes from a ray-cast lookup table.
    """

    field: LikelihoodField
    lookup: RangeLookup
    params: ShortParams

    def log_likelihood(self, z: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
        """log p(z_t | x_t) [M] for one scan ``z [B]`` and particles ``x [M, 3]``."""
        return jnp.sum(self.beam_log_likelihood(z, x), axis=1)

    def beam_log_likelihood(self, z: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
        """Per-beam log p(z_tb | x_t) [M, B]."""
        expected = self.lookup.expected_ranges(self.field.sensor, x)
        return mix_short(self.field.beam_log_likelihood(z, x), z[None], expected, self.params,
                         self.field.sensor.max_range)


def mix_short(log_lf: jnp.ndarray, z: jnp.ndarray, expected: jnp.ndarray, params: ShortParams,
              max_range) -> jnp.ndarray:
    """Per-beam log of (1 - z_short)·p_LF + z_short·p_short from the field's per-beam
    ``log_lf``, the readings ``z`` and expected ranges ``expected`` (broadcastable)."""
    return short_components(log_lf, z, expected, params, max_range)[0]


def short_components(log_lf: jnp.ndarray, z: jnp.ndarray, expected: jnp.ndarray,
                     params: ShortParams, max_range):
    """(:func:`mix_short`, the log of its short part z_short·p_short(z | z*)); a max-range
    reading is no short reading: the field's z_max term alone, short part -inf."""
    w = params.z_short
    kept = jnp.log1p(-w) + log_lf
    expected = jnp.where(expected > 0, expected + params.range_bias, 0.0)
    log_short = jnp.where(z >= max_range, -jnp.inf,
                          jnp.log(w) + short_log_density(z, expected, params.lambda_short))
    return jnp.logaddexp(kept, log_short), log_short


class DistanceFilter(NamedTuple):
    """The distance filter of Fox, Burgard & Thrun (1999, "Markov localization for mobile robots
    in dynamic environments", §3.2) over the likelihood field with short readings: a beam whose
    reading was, under the predicted belief, more probably caused by something the map lacks
    than by the map, P(short | z_b, bel) > ``threshold``, is left out for every particle; the
    other beams score by the mixture of :class:`ShortReadings`.

    P(short | z_b, bel) = Σ_i w_i z_short p_short(z_b | z*_i) / Σ_i w_i p(z_b | x_i) is the
    posterior of the mixture's short component with the particles' weights w_i as the prior over
    poses. A reading short of z* in open space (the sofa, a counter, a person) gets most of it
    under a cloud that agrees where the map is open; one whose endpoint lands on a mapped face,
    or passes through a mapped wall, gets little. Per-particle short densities would let a
    wrong particle that puts the reading next to some mapped wall win on it; deciding once per
    scan removes that pull, and a scan of unmapped objects alone becomes an odometry step.
    """

    short: ShortReadings
    threshold: jnp.ndarray

    def log_likelihood(self, z: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
        """log p(z_t | x_t) [M] under a uniform belief over ``x``."""
        return self.belief_log_likelihood(z, x, jnp.full(x.shape[0], -jnp.log(x.shape[0]), x.dtype))

    def belief_log_likelihood(self, z: jnp.ndarray, x: jnp.ndarray, log_w: jnp.ndarray) -> jnp.ndarray:
        """log p(z_t | x_t) [M] over the beams kept under the belief ``log_w [M]`` (normalized)."""
        log_p, log_short = self.components(z, x)
        keep = ~(short_posterior(log_p, log_short, log_w) > self.threshold)
        return jnp.sum(jnp.where(keep[None, :], log_p, 0.0), axis=1)

    def components(self, z: jnp.ndarray, x: jnp.ndarray):
        """Per-beam [M, B] log p(z_b | x) of the mixture and log of its short part,
        log z_short p_short(z_b | z*(x)) (-inf for max-range readings, which are never short)."""
        sensor = self.short.field.sensor
        expected = self.short.lookup.expected_ranges(sensor, x)
        return short_components(self.short.field.beam_log_likelihood(z, x), z[None], expected,
                                self.short.params, sensor.max_range)


def short_posterior(log_p: jnp.ndarray, log_short: jnp.ndarray, log_w: jnp.ndarray) -> jnp.ndarray:
    """P(short | z_b, bel) [B]: the short component's share of the belief-averaged density of
    each beam, from per-beam log densities ``log_p`` and short parts ``log_short`` [M, B] and
    normalized log-weights ``log_w [M]``; 0 where no particle gives the reading any density."""
    num = jax.scipy.special.logsumexp(log_w[:, None] + log_short, axis=0)
    den = jax.scipy.special.logsumexp(log_w[:, None] + log_p, axis=0)
    return jnp.where(jnp.isfinite(den), jnp.exp(jnp.minimum(num - den, 0.0)), 0.0)
