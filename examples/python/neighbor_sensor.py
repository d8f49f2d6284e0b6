#!/usr/bin/env python3
"""An outside relative sensor for the swarm runtime, in Python (iceoryx2 0.10.0 from PyPI).

It joins a run's iceoryx2 domain, reads the world's truth (`swarm/world/truth`) and publishes
robot ROBOT's neighbour set on `swarm/robot/ROBOT/neighbors` in place of the simulated
relative_sensor: every other active robot within r_d, exact relative state p_i - p_j and
v_i - v_j, nearest first, at most NEIGHBOR_CAPACITY (32), then notifies the same-named event
service the agent sleeps on. It answers every truth sample it sees, so it follows the world in
lockstep as in realtime. It ends when the world's truth publisher leaves (the run ended), on
SIGINT/SIGTERM, or with an error if no world shows up within --wait seconds.

The detection radius r_d comes from the run itself (`swarm/run/info`, which `swarm run`
publishes once every external stream has its publisher, with the start time and the step
parameters) unless --r-d or --scenario gives it.

    swarm run --mode lockstep --external neighbors:0 --domain demo &
    python3 examples/python/neighbor_sensor.py --domain demo --robot 0

Put a real sensor driver where `sense()` is; keep the header rules (see docs/CONTRACT.md).
"""

import argparse
import ctypes
import signal
import sys
import time

import iceoryx2 as iox2

import swarm_msgs as m

_stop = False


def _on_signal(_signum, _frame):
    global _stop
    _stop = True


def sense(truth: m.Truth, i: int, r_d: float, out: m.Neighbors) -> None:
    """Robot i's neighbour set from the truth, exactly as relative_sensor::sense computes it
    (same float operations, same order: distance squared, then robot index)."""
    me = truth.robots[i]
    found = []
    if me.active & m.FLAG_ACTIVE:
        r2 = r_d * r_d
        for j in range(truth.count):
            other = truth.robots[j]
            if j == i or not other.active & m.FLAG_ACTIVE:
                continue
            dx = me.p[0] - other.p[0]
            dy = me.p[1] - other.p[1]
            d2 = dx * dx + dy * dy
            if d2 <= r2:
                found.append((d2, j))
    found.sort()
    kept = found[: m.NEIGHBOR_CAPACITY]
    out.count = len(kept)
    out.truncated = len(found) - len(kept)
    ctypes.memset(ctypes.addressof(out.rel), 0, ctypes.sizeof(out.rel))
    for k, (_, j) in enumerate(kept):
        other = truth.robots[j]
        rel = out.rel[k]
        rel.p[0] = me.p[0] - other.p[0]
        rel.p[1] = me.p[1] - other.p[1]
        rel.v[0] = me.v[0] - other.v[0]
        rel.v[1] = me.v[1] - other.v[1]


def wait_run_info(node, wait_s: float):
    """The run's information (`swarm/run/info`: start time, step parameters, r_d), or None if
    none came within wait_s. A subscriber that comes after it went out still gets it."""
    sub = m.open_pubsub(node, m.RUN_INFO_SERVICE, m.RunInfo, m.RUN_INFO_QOS).subscriber_builder().create()
    wake = m.open_event(node, m.RUN_INFO_SERVICE).listener_builder().create()
    deadline = time.monotonic() + wait_s
    while not _stop and time.monotonic() < deadline:
        sample = sub.receive()
        if sample is not None:
            info = m.RunInfo()
            ctypes.memmove(ctypes.addressof(info), sample.payload_ptr, ctypes.sizeof(m.RunInfo))
            sample.delete()
            return info
        wake.timed_wait(iox2.Duration.from_millis(100))
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--domain", default=m.DEFAULT_DOMAIN, help="the run's domain (swarm run --domain)")
    ap.add_argument("--robot", type=int, default=0, help="whose neighbours to publish")
    ap.add_argument("--r-d", type=float, default=None, help="detection radius r_d (m; default: the run's)")
    ap.add_argument("--scenario", help="or read r_d from a scenario TOML (e.g. the run directory's scenario.toml)")
    ap.add_argument("--wait", type=float, default=60.0, help="seconds to wait for the world to appear")
    args = ap.parse_args()

    if args.r_d is None and args.scenario:
        import tomllib

        with open(args.scenario, "rb") as f:
            args.r_d = float(tomllib.load(f)["controller"]["r_d"])
    if args.r_d is not None and not (args.r_d > 0.0):
        ap.error(f"--r-d must be positive, got {args.r_d}")
    m.check_layout()
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)

    node = m.create_node(args.domain, f"neighbor_sensor-{args.robot}")
    truth_svc = m.open_pubsub(node, m.TRUTH_SERVICE, m.Truth, m.TRUTH_QOS)
    truth_sub = truth_svc.subscriber_builder().create()
    truth_wake = m.open_event(node, m.TRUTH_SERVICE).listener_builder().create()
    service = m.robot_service(args.robot, "neighbors")
    nbr_svc = m.open_pubsub(node, service, m.Neighbors, m.NEIGHBORS_QOS)
    try:
        publisher = m.create_publisher(nbr_svc)
    except iox2.PublisherCreateError as e:
        print(f"neighbor_sensor: {service} already has its one publisher ({e}); is robot "
              f"{args.robot}'s neighbors stream external in the run?", file=sys.stderr)
        return 2
    notifier = m.open_event(node, service).notifier_builder().create()
    # after the publisher: swarm run publishes the run's information once it sees it
    if args.r_d is None:
        info = wait_run_info(node, args.wait)
        if info is None:
            print(f"neighbor_sensor: no {m.RUN_INFO_SERVICE} in domain {args.domain!r} within {args.wait} s "
                  f"(give --r-d to run without it)", file=sys.stderr)
            return 1
        args.r_d = info.r_d
        mode = "lockstep" if info.mode == m.RUN_MODE_LOCKSTEP else "realtime"
        print(f"neighbor_sensor: run of {info.robots} robots, {mode}, T = {info.control_period_ns / 1e6} ms, "
              f"{info.total_steps} steps of {info.dt_ns / 1e6} ms", file=sys.stderr)
    print(f"neighbor_sensor: publishing {service} in domain {args.domain!r} (r_d = {args.r_d} m)", file=sys.stderr)

    truth = m.Truth()
    out = m.Neighbors()
    seq = 0
    last_t = None
    seen_world = False
    started = time.monotonic()
    size = ctypes.sizeof(m.Truth)
    while not _stop:
        truth_wake.timed_wait(iox2.Duration.from_millis(100))
        got = False
        while True:
            sample = truth_sub.receive()
            if sample is None:
                break
            ctypes.memmove(ctypes.addressof(truth), sample.payload_ptr, size)
            sample.delete()  # hand the chunk back at once (at most 2 may be held)
            got = True
        if not got:
            if truth_svc.dynamic_config.number_of_publishers == 0:
                if seen_world:
                    break  # the world left: the run is over
                if time.monotonic() - started > args.wait:
                    print(f"neighbor_sensor: no world published {m.TRUTH_SERVICE} in domain "
                          f"{args.domain!r} within {args.wait} s", file=sys.stderr)
                    return 1
            continue
        seen_world = True
        t = truth.header.sample_time_ns
        if last_t is not None and t <= last_t:
            continue
        if args.robot >= truth.count:
            print(f"neighbor_sensor: robot {args.robot} does not exist (the run has {truth.count})", file=sys.stderr)
            return 2
        sense(truth, args.robot, args.r_d, out)
        out.header.seq = seq
        out.header.sample_time_ns = t
        out.header.source = args.robot
        out.header.publish_time_ns = time.monotonic_ns()  # CLOCK_MONOTONIC on Linux
        publisher.send_copy(out)
        notifier.notify()
        seq += 1
        last_t = t
    print(f"neighbor_sensor: published {seq} samples", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
