"""Real robots' laser logs: CARMEN logs and ROS bags read into one :class:`LaserLog`."""

from spcoa_jax.logs.laser_log import LaserLog, log_sensor, log_stream, read_log, split_log

__all__ = ["LaserLog", "log_sensor", "log_stream", "read_log", "split_log"]
