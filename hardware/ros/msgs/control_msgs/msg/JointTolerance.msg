# control_msgs/JointTolerance (ROS 1 interface, written from its public definition).
# A tolerance of 0 means "use the controller's default"; negative means "no tolerance".
string name
float64 position  # rad or m
float64 velocity  # rad/s or m/s
float64 acceleration  # rad/s^2 or m/s^2
