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
import ros2_types as r  # noqa: E402

os.environ.setdefault("CYCLONEDDS_URI", r.LOOPBACK_CONFIG)

from cyclonedds.core import Qos, Policy  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.internal import InvalidSample  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("domain_id", type=int)
ap.add_argument("robots", type=int)
ap.add_argument("out")
ap.add_argument("--quiet", type=float, default=3.0)
ap.add_argument("--timeout", type=float, default=120.0)
a = ap.parse_args()

dp = DomainParticipant(a.domain_id)
best_effort = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(100))
reliable = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(100))

readers = []  # (kind, robot, reader)
for i in range(a.robots):
    for leaf, typ, qos in [("odom", r.Odometry, best_effort), ("odom_estimate", r.Odometry, best_effort),
                           ("neighbors", r.Neighbors, best_effort), ("cmd", r.AccelStamped, reliable)]:
        readers.append((leaf, i, DataReader(dp, Topic(dp, f"rt/swarm/robot_{i}/{leaf}", typ), qos=qos)))
readers.append(("clock", None, DataReader(dp, Topic(dp, "rt/clock", r.Clock), qos=best_effort)))
readers.append(("tf", None, DataReader(dp, Topic(dp, "rt/tf", r.TFMessage), qos=reliable)))
readers.append(("robot_states", None, DataReader(dp, Topic(dp, "rt/swarm/robot_states", r.RobotStates), qos=best_effort)))
readers.append(("markers", None, DataReader(dp, Topic(dp, "rt/swarm/markers", r.MarkerArray), qos=reliable)))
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
