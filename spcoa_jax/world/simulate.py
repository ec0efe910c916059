"""Turn a true trajectory into what the robot records: noisy odometry and range scans."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from spcoa_jax.robot.motion import OdometryNoise, add_odometry_noise, odometry_increments
from spcoa_jax.robot.sensor import BeamParams, RangeSensor, RayCaster, sample_beam_model
from spcoa_jax.world.stream import Stream

# Compiling the generator takes seconds, and it would repeat for every trajectory length: the
# poses are padded to a multiple of this, so the trials of a world share one compiled generator.
# The draws of the first T steps do not depend on the padding (partitionable Threefry: each
# element's bits come from its own index), so a stream is the same as unpadded.
STEP_BUCKET = 1024


def simulate_stream(key, caster: RayCaster, sensor: RangeSensor, x0: jnp.ndarray,
                    x_true: jnp.ndarray, odometry_noise: OdometryNoise,
                    scan_noise: BeamParams) -> Stream:
    """Odometry increments with motion-model noise and beam-model scans along ``x_true [T, 3]``.

    The readings are drawn from the same models MCL uses, so a filter with matching parameters is
    the exact Bayes filter for the generated data.
    """
    x_true = jnp.asarray(x_true, jnp.float32)
    steps = x_true.shape[0]
    padded = jnp.concatenate([x_true, jnp.repeat(x_true[-1:], -steps % STEP_BUCKET, axis=0)])
    u, z = _simulate(key, caster, sensor, jnp.asarray(x0, jnp.float32), padded, odometry_noise,
                     scan_noise)
    return Stream(u[:steps], z[:steps], x_true, jnp.asarray(x0, jnp.float32))


@jax.jit
def _simulate(key, caster: RayCaster, sensor: RangeSensor, x0, x_true, odometry_noise,
              scan_noise):
    k_odom, k_scan = jax.random.split(key)
    poses = jnp.concatenate([x0[None], x_true])
    u = add_odometry_noise(k_odom, odometry_increments(poses), odometry_noise)
    expected = jax.lax.map(lambda x: caster.expected_ranges(sensor, x), x_true, batch_size=256)
    return u, sample_beam_model(k_scan, expected, scan_noise, sensor.max_range)
