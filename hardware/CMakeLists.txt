# hardware: live-robot backends of core's robot interface (ROS 1), built when their packages are present.
