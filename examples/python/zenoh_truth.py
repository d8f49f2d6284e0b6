#!/usr/bin/env python3
"""An outside Zenoh client of a swarm bridge, in Python (eclipse-zenoh 1.x from PyPI).

It connects to a bridge's Zenoh endpoint, subscribes to the bridged truth
(`swarm/<domain>/world/truth`) and decodes each message: its payload is 1..n whole samples,
oldest first (what the bridge drained in one wake-up), each the contract's bytes as in shared
memory (`swarm_msgs.Truth`); an empty payload is a wake-up alone. It prints one JSON line per
sample: seq, sample time, robot count and every valid robot's position; the sample's place in
its message, the wake-up flag (set on the last sample of a message that carries it) and the
bridge's send time. It stops after --count samples, or with an error after --wait seconds
without one.

    swarm bridge --domain demo --listen tcp/127.0.0.1:7447 --export truth --peer-timeout 0 &
    python3 examples/python/zenoh_truth.py --connect tcp/127.0.0.1:7447 --domain demo --count 5
"""

import argparse
import ctypes
import json
import queue
import struct
import sys

import zenoh

import swarm_msgs as m


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True, help="the bridge's endpoint, e.g. tcp/127.0.0.1:7447")
    ap.add_argument("--domain", default="swarm", help="the domain in the key expressions")
    ap.add_argument("--count", type=int, default=1, help="samples to print")
    ap.add_argument("--wait", type=float, default=30.0, help="seconds to wait for each sample")
    a = ap.parse_args()

    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("connect/endpoints", json.dumps([a.connect]))
    key = f"swarm/{a.domain}/world/truth"
    q: "queue.Queue[zenoh.Sample]" = queue.Queue()
    with zenoh.open(cfg) as session:
        sub = session.declare_subscriber(key, lambda s: q.put(s))
        printed = 0
        while printed < a.count:
            try:
                s = q.get(timeout=a.wait)
            except queue.Empty:
                print(f"zenoh_truth: no sample on {key} within {a.wait} s", file=sys.stderr)
                return 1
            payload = s.payload.to_bytes()
            if not payload:
                continue  # a wake-up alone
            size = ctypes.sizeof(m.Truth)
            if len(payload) % size != 0:
                print(f"zenoh_truth: {len(payload)} bytes, not a whole number of {size}-byte Truth samples",
                      file=sys.stderr)
                return 1
            att = s.attachment.to_bytes() if s.attachment is not None else b""
            flags, sent_ns = struct.unpack("<BQ", att) if len(att) == 9 else (None, None)
            n = len(payload) // size
            for k in range(n):
                if printed == a.count:
                    break
                t = m.Truth.from_buffer_copy(payload, k * size)
                robots = [[t.robots[i].p[0], t.robots[i].p[1]] for i in range(t.count)]
                notify = bool(flags & 1) and k == n - 1 if flags is not None else None
                print(json.dumps({"seq": t.header.seq, "sample_time_ns": t.header.sample_time_ns,
                                  "source": t.header.source, "count": t.count, "p": robots,
                                  "index": k, "samples": n, "notify": notify, "sent_ns": sent_ns}),
                      flush=True)
                printed += 1
        sub.undeclare()
    return 0


if __name__ == "__main__":
    sys.exit(main())
