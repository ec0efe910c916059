"""What the simulator and the filter share: the occupancy grid a robot moves in, its pose
arithmetic, the odometry motion model (Probabilistic Robotics table 5.6) and the range sensor
models (ray casting, beam model, likelihood field and its variants), and occupancy mapping from
known poses."""

from spcoa_jax._exports import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "spcoa_jax.robot.grid": ["OccupancyGrid", "free_mask", "make_grid", "sample_free_poses"],
    "spcoa_jax.robot.mapping": ["MapSettings", "build_map"],
    "spcoa_jax.robot.motion": ["OdometryNoise", "make_noise", "sample_motion"],
    "spcoa_jax.robot.pose": ["weighted_pose_mean"],
    "spcoa_jax.robot.sensor": ["BeamSkip", "CoarseToFine", "DistanceFilter", "LikelihoodField", "RangeSensor",
                               "SensorModel", "ShortReadings", "Tempered", "beam_skip",
                               "likelihood_field", "likelihood_field_params", "make_sensor",
                               "ray_caster"],
})
