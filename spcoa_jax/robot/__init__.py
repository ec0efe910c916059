"""What the simulator and the filter share: the occupancy grid a robot moves in, its pose
arithmetic, the odometry motion model (Probabilistic Robotics table 5.6) and the range sensor
models (ray casting, beam model, likelihood field and its variants)."""

from spcoa_jax.robot.grid import OccupancyGrid, free_mask, make_grid, sample_free_poses
from spcoa_jax.robot.motion import OdometryNoise, make_noise, sample_motion
from spcoa_jax.robot.pose import weighted_pose_mean
from spcoa_jax.robot.sensor import (BeamSkip, DistanceFilter, LikelihoodField, RangeSensor,
                                    SensorModel, ShortReadings, Tempered, beam_skip,
                                    likelihood_field, likelihood_field_params, make_sensor,
                                    ray_caster)

__all__ = ["BeamSkip", "DistanceFilter", "LikelihoodField", "OccupancyGrid", "OdometryNoise",
           "RangeSensor", "SensorModel", "ShortReadings", "Tempered", "beam_skip", "free_mask",
           "likelihood_field", "likelihood_field_params", "make_grid", "make_noise",
           "make_sensor", "ray_caster", "sample_free_poses", "sample_motion",
           "weighted_pose_mean"]
