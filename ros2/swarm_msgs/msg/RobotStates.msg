# Every robot's state at one instant of the truth: what nav_msgs/Odometry cannot say, so that a
# ROS 2 node can apply the neighbour rule exactly for the whole run (docs/ROS2.md).
std_msgs/Header header   # stamp = the truth's sample time on the run's clock; frame_id = "world"
bool[] active            # active[i]: robot i has not passed the finishing line (senses, is sensed)
