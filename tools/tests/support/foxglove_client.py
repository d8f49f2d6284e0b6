"""A Foxglove WebSocket client (subprotocol foxglove.sdk.v1) for the live-view test.

Connects to URL, subscribes to /swarm/scene and /swarm/tube, decodes SCENES SceneUpdate
messages of the scene (protobuf, parsed by hand below: no protobuf package) and prints one JSON
line per scene: {"log_time_ns": …, "robots": M, "positions": [[x, y], …], "tube_lines": n}
(n: lines of the newest tube message so far).
Usage: python foxglove_client.py URL SCENES
"""
import json
import struct
import sys

from websockets.sync.client import connect


def fields(buf):
    """(tag, wire type, value) of a protobuf message; value bytes for length-delimited."""
    i = 0
    while i < len(buf):
        key, i = varint(buf, i)
        tag, wt = key >> 3, key & 7
        if wt == 0:
            v, i = varint(buf, i)
        elif wt == 1:
            v = buf[i:i + 8]
            i += 8
        elif wt == 2:
            n, i = varint(buf, i)
            v = buf[i:i + n]
            i += n
        elif wt == 5:
            v = buf[i:i + 4]
            i += 4
        else:
            raise ValueError(f"wire type {wt}")
        yield tag, wt, v


def varint(buf, i):
    shift = result = 0
    while True:
        b = buf[i]
        i += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, i
        shift += 7


def sub(buf, tag):
    return [v for t, wt, v in fields(buf) if t == tag and wt == 2]


def double(buf, tag):
    for t, wt, v in fields(buf):
        if t == tag and wt == 1:
            return struct.unpack("<d", v)[0]
    return 0.0


def decode_scene(payload):
    robots, positions, tube_lines = 0, [], 0
    for ent in sub(payload, 2):  # SceneUpdate.entities
        ident = (sub(ent, 3) or [b""])[0].decode()  # SceneEntity.id
        if ident == "tube":
            tube_lines = len(sub(ent, 11))  # lines
        elif ident.startswith("robot/"):
            robots += 1
            cyl = sub(ent, 10)[0]  # cylinders
            pos = sub(sub(cyl, 1)[0], 1)[0]  # pose.position
            positions.append([double(pos, 1), double(pos, 2)])
    return robots, positions, tube_lines


def main():
    url, want = sys.argv[1], int(sys.argv[2])
    with connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=20) as ws:
        channel = None
        tube_channel = None
        tube_lines = 0
        got = 0
        while got < want:
            msg = ws.recv(timeout=30)
            if isinstance(msg, str):
                m = json.loads(msg)
                if m.get("op") == "advertise":
                    subs = []
                    for ch in m["channels"]:
                        if ch["topic"] in ("/swarm/scene", "/swarm/tube"):
                            assert ch["schemaName"] == "foxglove.SceneUpdate", ch
                            sid = 1 if ch["topic"] == "/swarm/scene" else 2
                            if sid == 1:
                                channel = ch["id"]
                            else:
                                tube_channel = ch["id"]
                            subs.append({"id": sid, "channelId": ch["id"]})
                    if subs:
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                continue
            if msg[0] != 1:  # opcode 1: message data
                continue
            sub_id, log_time = struct.unpack_from("<IQ", msg, 1)
            robots, positions, lines = decode_scene(msg[13:])
            if sub_id == 2:
                tube_lines = lines
                continue
            print(json.dumps({"log_time_ns": log_time, "robots": robots, "positions": positions, "tube_lines": tube_lines}), flush=True)
            got += 1


if __name__ == "__main__":
    main()
