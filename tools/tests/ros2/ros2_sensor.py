"""A ROS 2 sensor node on Eclipse Cyclone DDS (PyPI cyclonedds): computes robot R's neighbours
from every robot's `/swarm/robot_<j>/odom` (nav_msgs/Odometry, the truth) the way the swarm's
relative sensor does (docs/CONTRACT.md, "The neighbour rule": every other robot within r_d,
squared distance <= r_d^2, nearest first, ties by index, at most 32, i minus j) and publishes
swarm_msgs/Neighbors on `/swarm/robot_R/neighbors_in`, stamped with the odometry's time: the
tick it answers. Which robots are active (have not passed the finishing line: an inactive robot
neither senses nor is sensed) it reads from `/swarm/robot_states` (swarm_msgs/RobotStates) of
the same time, so it is exact for the whole run.

usage: ros2_sensor.py DOMAIN_ID ROBOTS ROBOT R_D [--timeout S] [--quiet S] [--mode MODE]
MODE (test (d)): good (default); mixed (tick k: k % 5 = 0 good, 1 NaN in a neighbour, 2 the
stamp 1 s ahead, 3 the robot field R+1, 4 thirty-three neighbours). --stop-after K: the node
leaves (dies) after K samples.
Prints `ready` once its reader and writer exist, `published the first` after its first sample; ends when no odometry came for --quiet s."""

import argparse
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))
import ros2_node as dds  # noqa: E402 (sets CYCLONEDDS_URI before cyclonedds loads)
import ros2_types as r  # noqa: E402
from ros2_node import InvalidSample  # noqa: E402


ap = argparse.ArgumentParser()
ap.add_argument("domain_id", type=int)
ap.add_argument("robots", type=int)
ap.add_argument("robot", type=int)
ap.add_argument("r_d", type=float)
ap.add_argument("--timeout", type=float, default=300.0)
ap.add_argument("--quiet", type=float, default=5.0)
ap.add_argument("--mode", default="good")
ap.add_argument("--stop-after", type=int, default=0)
a = ap.parse_args()

dp = dds.participant(a.domain_id)
reliable = dds.reliable(64)
odom = [dds.reader(dp, f"/swarm/robot_{j}/odom", r.Odometry, reliable) for j in range(a.robots)]
active = dds.reader(dp, "/swarm/robot_states", r.RobotStates, reliable)
out = dds.writer(dp, f"/swarm/robot_{a.robot}/neighbors_in", r.Neighbors, reliable)
print("ready", flush=True)

states = {}  # t -> {j: (p, v)}
actives = {}  # t -> [bool per robot]
sent = 0
start = time.monotonic()
last = None


def neighbours(t, s, act):
    me = s[a.robot]
    found = []
    for j in range(a.robots):
        if j == a.robot or not act[a.robot] or not act[j]:
            continue
        dx = me[0][0] - s[j][0][0]
        dy = me[0][1] - s[j][0][1]
        d2 = dx * dx + dy * dy
        if d2 <= a.r_d * a.r_d:
            found.append((d2, j))
    found.sort()
    kept = found[:32]
    rel = [r.Neighbor(p=[me[0][0] - s[j][0][0], me[0][1] - s[j][0][1]],
                      v=[me[1][0] - s[j][1][0], me[1][1] - s[j][1][1]]) for _, j in kept]
    return r.Neighbors(header=r.Header(stamp=dds.stamp(t), frame_id="world"),
                       robot=a.robot, truncated=len(found) - len(kept), neighbors=rel)


while time.monotonic() - start < a.timeout:
    got = 0
    for j, rd in enumerate(odom):
        for m in rd.take(N=64):
            if isinstance(m, InvalidSample):
                continue
            got += 1
            t = r.stamp_ns(m.header.stamp)
            states.setdefault(t, {})[j] = ((m.pose.pose.position.x, m.pose.pose.position.y),
                                          (m.twist.twist.linear.x, m.twist.twist.linear.y))
    for m in active.take(N=64):
        if isinstance(m, InvalidSample):
            continue
        got += 1
        actives[r.stamp_ns(m.header.stamp)] = list(m.active)
    now = time.monotonic()
    if got:
        last = now
    elif last is not None and now - last > a.quiet:
        break
    for t in sorted(states):
        if len(states[t]) < a.robots or t not in actives:
            continue
        msg = neighbours(t, states.pop(t), actives.pop(t))
        bad = sent % 5 if a.mode == "mixed" else 0
        if bad == 1:
            msg.neighbors = msg.neighbors or [r.Neighbor(p=[0.5, 0.0], v=[0.0, 0.0])]
            msg.neighbors[0].p = [math.nan, 0.0]
        elif bad == 2:
            msg.header.stamp.sec += 1
        elif bad == 3:
            msg.robot = a.robot + 1
        elif bad == 4:
            msg.neighbors = [r.Neighbor(p=[1.0, 1.0], v=[0.0, 0.0])] * 33
        out.write(msg)
        sent += 1
        if sent == 1:
            print("published the first", flush=True)
        if a.stop_after and sent >= a.stop_after:
            print(f"dying after {sent}", file=sys.stderr, flush=True)
            os._exit(0)
    if not got:
        time.sleep(0.0005)

print(f"published {sent}", file=sys.stderr, flush=True)
