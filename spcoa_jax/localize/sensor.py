"""Planar range sensor: geometry, simulated scans, beam model and likelihood-field model."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from kernels.raycast import cast_rays, cell_lookup, pad_table
from spcoa_jax.world.grid import OccupancyGrid, distance_field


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
        start, direction = beam_directions(self.sensor, x)            # [M,2], [M,B,2]
        end = start[:, None, :] + z[None, :, None] * direction        # [M,B,2]
        log_p = cell_lookup(self.log_p_cell, self.origin_xy, self.inv_res, end)
        is_max = z >= self.sensor.max_range
        return jnp.sum(jnp.where(is_max[None, :], self.log_p_max, log_p), axis=-1)


def _normalized(*weights):
    total = sum(weights)
    return tuple(w / total for w in weights)


def likelihood_field_table(distance: jnp.ndarray, outside_distance, params: LikelihoodFieldParams,
                           max_range) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Per-cell endpoint log-density (padded) and the log-probability of a max-range reading."""
    z_hit, z_rand, z_max = _normalized(params.z_hit, params.z_rand, params.z_max)
    d = pad_table(distance, outside_distance)
    log_hit = (jnp.log(z_hit) - 0.5 * (d / params.sigma_hit) ** 2
               - jnp.log(params.sigma_hit * jnp.sqrt(2 * jnp.pi)))
    log_p = jnp.logaddexp(log_hit, jnp.log(z_rand / max_range))
    return log_p.astype(jnp.float32), jnp.log(z_max)


def likelihood_field(grid: OccupancyGrid, sensor: RangeSensor,
                     params: LikelihoodFieldParams | None = None,
                     distance: jnp.ndarray | None = None) -> LikelihoodField:
    """Build the likelihood-field model of ``grid`` (``distance`` = its distance field, metres)."""
    params = likelihood_field_params() if params is None else params
    distance = distance_field(grid) if distance is None else distance
    # Off-map endpoints count as far from everything, as in amcl.
    log_p_cell, log_p_max = likelihood_field_table(distance, jnp.max(distance), params,
                                                   sensor.max_range)
    return LikelihoodField(log_p_cell, grid.origin[:2], 1.0 / grid.resolution, sensor, log_p_max)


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


class RayCaster(NamedTuple):
    """A map prepared for ray casting: padded distance field (solid outside the map)."""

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
    return RayCaster(pad_table(distance, 0.0), grid.origin[:2], grid.resolution)


def beam_log_density(z: jnp.ndarray, expected: jnp.ndarray, params: BeamParams, max_range):
    """Per-beam log p(z | z*) of the four-part beam mixture; max readings get the point mass."""
    z_hit, z_short, z_max, z_rand = _normalized(params.z_hit, params.z_short, params.z_max,
                                                params.z_rand)
    sigma, lam = params.sigma_hit, params.lambda_short
    # p_hit is the Gaussian truncated to [0, max_range], normalized as the table's η says.
    mass = 0.5 * (jax.scipy.special.erf((max_range - expected) / (sigma * jnp.sqrt(2.0)))
                  - jax.scipy.special.erf(-expected / (sigma * jnp.sqrt(2.0))))
    log_hit = (-0.5 * ((z - expected) / sigma) ** 2 - jnp.log(sigma * jnp.sqrt(2 * jnp.pi))
               - jnp.log(jnp.maximum(mass, 1e-12)))
    # p_short is exponential on [0, z*], normalized by 1 - exp(-λ z*).
    log_short = jnp.where(z <= expected,
                          jnp.log(lam) - lam * z - jnp.log(-jnp.expm1(-lam * jnp.maximum(expected, 1e-6))),
                          -jnp.inf)
    log_rand = -jnp.log(max_range)
    continuous = jnp.logaddexp(jnp.logaddexp(jnp.log(z_hit) + log_hit, jnp.log(z_short) + log_short),
                               jnp.log(z_rand) + log_rand)
    return jnp.where(z >= max_range, jnp.log(z_max), continuous)


class BeamModel(NamedTuple):
    """The beam model on one map: ray casts every particle's beams (exact but costly)."""

    caster: RayCaster
    sensor: RangeSensor
    params: BeamParams

    def log_likelihood(self, z: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
        expected = self.caster.expected_ranges(self.sensor, x)
        return jnp.sum(beam_log_density(z, expected, self.params, self.sensor.max_range), -1)


def sample_beam_model(key, expected: jnp.ndarray, params: BeamParams, max_range) -> jnp.ndarray:
    """Draw readings from the beam mixture around the noise-free ranges ``expected``."""
    k_part, k_hit, k_short, k_rand = jax.random.split(key, 4)
    weights = jnp.stack(_normalized(params.z_hit, params.z_short, params.z_max, params.z_rand))
    part = jax.random.categorical(k_part, jnp.log(weights), shape=expected.shape)
    hit = expected + params.sigma_hit * jax.random.truncated_normal(
        k_hit, -expected / params.sigma_hit, (max_range - expected) / params.sigma_hit,
        expected.shape)
    # Exponential truncated to [0, z*] by inverting its CDF.
    v = jax.random.uniform(k_short, expected.shape)
    short = -jnp.log1p(-v * -jnp.expm1(-params.lambda_short * expected)) / params.lambda_short
    rand = jax.random.uniform(k_rand, expected.shape, maxval=max_range)
    z = jnp.choose(part, [hit, short, jnp.full_like(expected, max_range), rand], mode="clip")
    return jnp.clip(z, 0.0, max_range)
