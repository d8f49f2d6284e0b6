"""A ROS 2 node on Eclipse Cyclone DDS (PyPI cyclonedds) that subscribes to a swarm's topics
(`rt/...`, ROS 2's DDS names) and writes what it received as JSON: the test compares it with
record.mcap.

usage: ros2_listen.py DOMAIN_ID ROBOTS OUT.json [--quiet S] [--timeout S]
Prints `ready` once its readers exist; ends after --quiet seconds without a sample once one
came (or --timeout in all)."""

import argparse
import json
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
ap.add_argument("out")
ap.add_argument("--quiet", type=float, default=3.0)
ap.add_argument("--timeout", type=float, default=120.0)
a = ap.parse_args()

dp = dds.participant(a.domain_id)
best_effort = dds.best_effort(100)
reliable = dds.reliable(100)

readers = []  # (kind, robot, reader)
for i in range(a.robots):
    for leaf, typ, qos in [("odom", r.Odometry, best_effort), ("odom_estimate", r.Odometry, best_effort),
                           ("neighbors", r.Neighbors, best_effort), ("cmd", r.AccelStamped, reliable)]:
        readers.append((leaf, i, dds.reader(dp, f"/swarm/robot_{i}/{leaf}", typ, qos)))
readers.append(("clock", None, dds.reader(dp, "/clock", r.Clock, best_effort)))
readers.append(("tf", None, dds.reader(dp, "/tf", r.TFMessage, reliable)))
readers.append(("robot_states", None, dds.reader(dp, "/swarm/robot_states", r.RobotStates, best_effort)))
readers.append(("markers", None, dds.reader(dp, "/swarm/markers", r.MarkerArray, reliable)))
print("ready", flush=True)

got = {}
def add(kind, i, rec):
    got.setdefault(kind if i is None else f"{kind}/{i}", []).append(rec)

def xy(v):
    return [v.x, v.y]

start = time.monotonic()
last = None
while time.monotonic() - start < a.timeout:
    n = 0
    for kind, i, rd in readers:
        for s in rd.take(N=200):
            if isinstance(s, InvalidSample):
                continue  # a writer's unregistration, no data
            n += 1
            if kind in ("odom", "odom_estimate"):
                add(kind, i, {"t": r.stamp_ns(s.header.stamp), "frame": s.header.frame_id, "child": s.child_frame_id,
                              "p": xy(s.pose.pose.position), "z": s.pose.pose.position.z,
                              "q": [s.pose.pose.orientation.x, s.pose.pose.orientation.y, s.pose.pose.orientation.z, s.pose.pose.orientation.w],
                              "v": xy(s.twist.twist.linear)})
            elif kind == "neighbors":
                add(kind, i, {"t": r.stamp_ns(s.header.stamp), "robot": s.robot, "truncated": s.truncated,
                              "rel": [[list(n.p), list(n.v)] for n in s.neighbors]})
            elif kind == "cmd":
                add(kind, i, {"t": r.stamp_ns(s.header.stamp), "a": xy(s.accel.linear)})
            elif kind == "robot_states":
                add(kind, None, {"t": r.stamp_ns(s.header.stamp), "frame": s.header.frame_id, "active": list(s.active)})
            elif kind == "clock":
                add(kind, None, {"t": r.stamp_ns(s.clock)})
            elif kind == "tf":
                add(kind, None, {"t": [r.stamp_ns(x.header.stamp) for x in s.transforms],
                                 "parent": [x.header.frame_id for x in s.transforms],
                                 "child": [x.child_frame_id for x in s.transforms],
                                 "p": [xy(x.transform.translation) for x in s.transforms]})
            elif kind == "markers":
                add(kind, None, {"t": r.stamp_ns(s.markers[0].header.stamp) if s.markers else None,
                                 "markers": [{"ns": m.ns, "id": m.id, "type": m.type, "p": xy(m.pose.position),
                                              "scale": [m.scale.x, m.scale.y], "points": len(m.points),
                                              "text": m.text, "frame": m.header.frame_id} for m in s.markers]})
    now = time.monotonic()
    if n:
        last = now
    elif last is not None and now - last > a.quiet:
        break
    time.sleep(0.005)

with open(a.out, "w") as f:
    json.dump(got, f)
print(f"done {sum(len(v) for v in got.values())}", flush=True)
