"""The far ends of `swarm bench --ros2`'s hop: a ROS 2 node on Eclipse Cyclone DDS (PyPI
cyclonedds) that receives geometry_msgs/AccelStamped on a topic and notes when each arrived
(CLOCK_MONOTONIC, `time.monotonic_ns()`), or one that publishes them stamped with the time it
sent each (the bare DDS hop: a Cyclone DDS publisher to a Cyclone DDS subscriber).

usage: ros2_hop.py DOMAIN_ID sub TOPIC [--quiet S] [--timeout S]
       ros2_hop.py DOMAIN_ID pub TOPIC --count N [--period S]
sub: prints `ready` once its reader exists, `first` at its first message, then, after --quiet s
without a message (or --timeout s in all), one `STAMP_NS ARRIVAL_NS` line per message whose
frame_id is not `warm`, and `done`.
pub: waits for a matched reader, writes 50 warm-up messages (frame_id `warm`), then N stamped
with the CLOCK_MONOTONIC time of their write, one per --period s; prints `sent N`."""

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
ap.add_argument("role", choices=["sub", "pub"])
ap.add_argument("topic")
ap.add_argument("--count", type=int, default=1000)
ap.add_argument("--period", type=float, default=0.002)
ap.add_argument("--quiet", type=float, default=2.0)
ap.add_argument("--timeout", type=float, default=300.0)
a = ap.parse_args()

dp = dds.participant(a.domain_id)
# the bridge writes commands reliable, keep last 10 (docs/ROS2.md, QoS)
qos = dds.reliable(100)


def stamp(ns, frame):
    return r.AccelStamped(header=r.Header(stamp=dds.stamp(ns), frame_id=frame))


if a.role == "sub":
    rd = dds.reader(dp, a.topic, r.AccelStamped, qos)
    print("ready", flush=True)
    got = []
    start = time.monotonic()
    last = None
    while time.monotonic() - start < a.timeout:
        for m in rd.take_iter(timeout=dds.duration(milliseconds=100)):
            now = time.monotonic_ns()
            if isinstance(m, InvalidSample):
                continue
            if last is None:
                print("first", flush=True)
            last = time.monotonic()
            if m.header.frame_id != "warm":
                got.append((r.stamp_ns(m.header.stamp), now))
        if last is not None and time.monotonic() - last > a.quiet:
            break
    print("\n".join(f"{s} {t}" for s, t in got))
    print("done", flush=True)
else:
    wr = dds.writer(dp, a.topic, r.AccelStamped, qos)
    t0 = time.monotonic()
    while not wr.get_matched_subscriptions():
        if time.monotonic() - t0 > a.timeout:
            sys.exit("no subscriber matched")
        time.sleep(0.01)
    for _ in range(50):
        wr.write(stamp(time.monotonic_ns(), "warm"))
        time.sleep(a.period)
    for _ in range(a.count):
        wr.write(stamp(time.monotonic_ns(), "world"))
        time.sleep(a.period)
    print(f"sent {a.count}", flush=True)
    time.sleep(0.5)
