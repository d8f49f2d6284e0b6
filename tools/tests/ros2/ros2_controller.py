"""A ROS 2 controller node on Eclipse Cyclone DDS (PyPI cyclonedds) that drives robot R: for
each `/swarm/robot_R/odom_estimate` (nav_msgs/Odometry, the robot's own estimate) it publishes
geometry_msgs/AccelStamped on `/swarm/robot_R/cmd_in`, stamped with the estimate's time (the
tick it answers): a = K (V - v), a speed controller towards V along the tube's start (+x).

usage: ros2_controller.py DOMAIN_ID ROBOT [--speed V] [--gain K] [--quiet S]
Prints `ready` once its reader and writer exist; ends when no estimate came for --quiet s."""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))
import ros2_node as dds  # noqa: E402 (sets CYCLONEDDS_URI before cyclonedds loads)
import ros2_types as r  # noqa: E402
from ros2_node import InvalidSample  # noqa: E402


ap = argparse.ArgumentParser()
ap.add_argument("domain_id", type=int)
ap.add_argument("robot", type=int)
ap.add_argument("--speed", type=float, default=0.5)
ap.add_argument("--gain", type=float, default=2.0)
ap.add_argument("--quiet", type=float, default=3.0)
ap.add_argument("--timeout", type=float, default=300.0)
a = ap.parse_args()

dp = dds.participant(a.domain_id)
est = dds.reader(dp, f"/swarm/robot_{a.robot}/odom_estimate", r.Odometry, dds.reliable(16))
out = dds.writer(dp, f"/swarm/robot_{a.robot}/cmd_in", r.AccelStamped, dds.reliable(16))
print("ready", flush=True)

sent, last, start = 0, None, time.monotonic()
while time.monotonic() - start < a.timeout:
    got = 0
    for m in est.take(N=16):
        if isinstance(m, InvalidSample):
            continue
        got += 1
        v = m.twist.twist.linear
        acc = r.Accel(linear=r.Vector3(x=a.gain * (a.speed - v.x), y=-a.gain * v.y, z=0.0))
        out.write(r.AccelStamped(header=r.Header(stamp=m.header.stamp, frame_id="world"), accel=acc))
        sent += 1
    now = time.monotonic()
    if got:
        last = now
    elif last is not None and now - last > a.quiet:
        break
    else:
        time.sleep(0.001)
print(f"commanded {sent}", file=sys.stderr, flush=True)
