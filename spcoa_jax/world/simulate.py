"""Turn a true trajectory into what the robot records: noisy odometry and range scans."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from spcoa_jax.localize.motion import OdometryNoise, add_odometry_noise, odometry_increments
from spcoa_jax.localize.sensor import BeamParams, RangeSensor, RayCaster, sample_beam_model
from spcoa_jax.world.stream import Stream


@jax.jit
def simulate_stream(key, caster: RayCaster, sensor: RangeSensor, x0: jnp.ndarray,
                    x_true: jnp.ndarray, odometry_noise: OdometryNoise,
                    scan_noise: BeamParams) -> Stream:
    """Odometry increments with motion-model noise and beam-model scans along ``x_true [T, 3]``.

    The readings are drawn from the same models MCL uses, so a filter with matching parameters is
    the exact Bayes filter for the generated data.
    """
    k_odom, k_scan = jax.random.split(key)
    poses = jnp.concatenate([jnp.asarray(x0, jnp.float32)[None], x_true])
    u = add_odometry_noise(k_odom, odometry_increments(poses), odometry_noise)
    expected = jax.lax.map(lambda x: caster.expected_ranges(sensor, x), x_true, batch_size=256)
    z = sample_beam_model(k_scan, expected, scan_noise, sensor.max_range)
    return Stream(u, z, jnp.asarray(x_true, jnp.float32), jnp.asarray(x0, jnp.float32))
