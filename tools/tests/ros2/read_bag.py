"""Reads a rosbag2 directory back twice, independently of the project's code: with PyPI
`rosbags` (the rosbag2 reader; messages deserialised with its ROS 2 Jazzy type store, plus
swarm_msgs registered from ros2/swarm_msgs/msg/*.msg) and, every message again, with PyPI
`mcap-ros2-support` (decoding from the ros2msg schema the bag carries). Writes JSON: per topic
its type, count, QoS depth and every message's stamp and key values.

usage: read_bag.py BAG_DIR MSG_DIR OUT.json"""

import json
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

bag, msg_dir, out = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
store = get_typestore(Stores.ROS2_JAZZY)
types = {}
for name in ("Neighbor", "Neighbors", "RobotStates"):
    types.update(get_types_from_msg((msg_dir / f"{name}.msg").read_text(), f"swarm_msgs/msg/{name}"))
store.register(types)


def ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def values(topic, m):
    if topic.endswith("/odom") or topic.endswith("/odom_estimate"):
        p, v = m.pose.pose.position, m.twist.twist.linear
        return {"t": ns(m.header.stamp), "p": [p.x, p.y], "v": [v.x, v.y], "child": m.child_frame_id}
    if topic.endswith("/cmd"):
        return {"t": ns(m.header.stamp), "a": [m.accel.linear.x, m.accel.linear.y]}
    if topic.endswith("/neighbors"):
        return {"t": ns(m.header.stamp), "robot": m.robot, "truncated": m.truncated,
                "rel": [[list(map(float, x.p)), list(map(float, x.v))] for x in m.neighbors]}
    if topic == "/swarm/robot_states":
        return {"t": ns(m.header.stamp), "frame": m.header.frame_id, "active": [bool(x) for x in m.active]}
    if topic == "/clock":
        return {"t": ns(m.clock)}
    if topic == "/tf":
        return {"t": ns(m.transforms[0].header.stamp), "p": [[x.transform.translation.x, x.transform.translation.y] for x in m.transforms]}
    if topic == "/swarm/markers":
        return {"t": ns(m.markers[0].header.stamp), "n": len(m.markers), "ns": sorted({x.ns for x in m.markers})}
    raise ValueError(topic)


result = {"topics": {}, "mcap_ros2": {}}
with Reader(bag) as reader:
    for c in reader.connections:
        result["topics"][c.topic] = {"type": c.msgtype, "count": c.msgcount,
                                     "depth": c.ext.offered_qos_profiles[0].depth if c.ext.offered_qos_profiles else None,
                                     "messages": []}
    for c, log_time, raw in reader.messages():
        m = store.deserialize_cdr(raw, c.msgtype)
        v = values(c.topic, m)
        v["log_time"] = log_time
        result["topics"][c.topic]["messages"].append(v)

files = sorted(bag.glob("*.mcap"))
with open(files[0], "rb") as f:
    r = make_reader(f, decoder_factories=[DecoderFactory()])
    result["profile"] = r.get_header().profile
    for schema, channel, message, decoded in r.iter_decoded_messages():
        e = result["mcap_ros2"].setdefault(channel.topic, {"schema": schema.name, "encoding": schema.encoding,
                                                         "message_encoding": channel.message_encoding, "count": 0, "messages": []})
        e["count"] += 1
        e["messages"].append(values(channel.topic, decoded))

with open(out, "w") as f:
    json.dump(result, f)
print("read", sum(t["count"] for t in result["topics"].values()))
