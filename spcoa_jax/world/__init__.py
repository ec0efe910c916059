"""Where the robot is taught: SpCoDataset folders (every layout) and explicit files, ROS
map_server maps, and the built-in generated worlds with their simulated streams."""

from spcoa_jax.world.ros_map import read_ros_map, write_ros_map
from spcoa_jax.world.scenario import Trial, make_test_trial, make_trial
from spcoa_jax.world.spcodataset import SpCoData, load_spcodataset, load_teaching_files
from spcoa_jax.world.stream import Stream

__all__ = ["SpCoData", "Stream", "Trial", "load_spcodataset", "load_teaching_files",
           "make_test_trial", "make_trial", "read_ros_map", "write_ros_map"]
