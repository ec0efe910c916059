"""Where the robot is taught: SpCoDataset folders (every layout) and explicit files, ROS
map_server maps, and the built-in generated worlds with their simulated streams."""

from spcoa_jax._exports import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "spcoa_jax.world.ros_map": ["read_ros_map", "write_ros_map"],
    "spcoa_jax.world.scenario": ["Trial", "make_test_trial", "make_trial"],
    "spcoa_jax.world.spcodataset": ["SpCoData", "load_spcodataset", "load_teaching_files"],
    "spcoa_jax.world.stream": ["Stream"],
})
