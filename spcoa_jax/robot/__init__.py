"""What the simulator and the filter share: the occupancy grid a robot moves in, its pose
arithmetic, the odometry motion model and the range sensor models."""
