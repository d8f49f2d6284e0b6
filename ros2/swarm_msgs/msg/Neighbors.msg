# Robot i's neighbour set at one instant: every other active robot within r_d, nearest first
# (docs/CONTRACT.md, Neighbors; docs/ROS2.md).
uint32 PLACEHOLDER=4294967295   # truncated of a lock-step placeholder: no neighbour set this tick

std_msgs/Header header   # stamp = the sample time on the run's clock; frame_id = "world"
uint32 robot             # i
uint32 truncated         # neighbours within r_d left out (capacity 32), or PLACEHOLDER
Neighbor[] neighbors     # nearest first, at most 32
