# control_msgs/GripperCommand (ROS 1 interface).
float64 position  # gap between the fingers, m
float64 max_effort  # N; negative = no limit
