#!/usr/bin/env python3
"""An outside relative sensor for the swarm runtime, in Python, on the swarm-client package.

It joins a run's domain, reads the world's truth and publishes robot ROBOT's neighbour set in
place of the simulated relative_sensor (the contract's neighbour rule, `swarm_client.sense`),
answering every truth sample it sees: it follows the world in lock-step as in realtime. It ends
when the world leaves (the run ended), on SIGINT/SIGTERM, or with an error if no world shows up
within --wait seconds. r_d comes from the run (`swarm/run/info`) unless --r-d or --scenario
gives it.

    pip install ./python        # swarm-client (and iceoryx2 0.10.0)
    swarm run --mode lockstep --external neighbors:0 --domain demo &
    python3 examples/python/neighbor_sensor.py --domain demo --robot 0

Put a real sensor driver where `sense()` is; the package keeps the contract's rules.
"""

import argparse
import signal
import sys
import time

from swarm_client import Domain, RunEnded, StreamTaken, msgs, sense

_stop = False


def _on_signal(_signum, _frame):
    global _stop
    _stop = True


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--domain", default=msgs.DEFAULT_DOMAIN, help="the run's domain (swarm run --domain)")
    ap.add_argument("--robot", type=int, default=0, help="whose neighbours to publish")
    ap.add_argument("--r-d", type=float, default=None, help="detection radius r_d (m; default: the run's)")
    ap.add_argument("--scenario", help="or read r_d from a scenario TOML (e.g. the run directory's scenario.toml)")
    ap.add_argument("--wait", type=float, default=60.0, help="seconds to wait for the world to appear")
    args = ap.parse_args()
    if args.r_d is None and args.scenario:
        import tomllib

        with open(args.scenario, "rb") as f:
            args.r_d = float(tomllib.load(f)["controller"]["r_d"])
    if args.r_d is not None and not args.r_d > 0.0:
        ap.error(f"--r-d must be positive, got {args.r_d}")
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)

    with Domain(args.domain, f"neighbor_sensor-{args.robot}") as d:
        try:
            pub = d.publisher("neighbors", args.robot)  # first: the run starts once it exists
        except StreamTaken as e:
            print(f"neighbor_sensor: {e}", file=sys.stderr)
            return 2
        truth = d.subscriber("truth")
        if args.r_d is None:
            try:
                info = d.wait_run_info(args.wait)
            except TimeoutError as e:
                print(f"neighbor_sensor: {e} (or give --r-d)", file=sys.stderr)
                return 1
            args.r_d = info.r_d
            mode = "lockstep" if info.mode == msgs.RUN_MODE_LOCKSTEP else "realtime"
            print(f"neighbor_sensor: run of {info.robots} robots, {mode}, T = {info.control_period_ns / 1e6} ms, "
                  f"{info.total_steps} steps of {info.dt_ns / 1e6} ms", file=sys.stderr)
        print(f"neighbor_sensor: publishing {pub.service} in domain {args.domain!r} (r_d = {args.r_d} m)",
              file=sys.stderr)
        started = time.monotonic()
        while not _stop:
            try:
                t = truth.next_sample(0.1)
            except RunEnded:
                break  # the world left: the run is over
            if t is None:
                if pub.seq == 0 and time.monotonic() - started > args.wait:
                    print(f"neighbor_sensor: no world published {truth.service} in domain {args.domain!r} "
                          f"within {args.wait} s", file=sys.stderr)
                    return 1
                continue
            if args.robot >= t.count:
                print(f"neighbor_sensor: robot {args.robot} does not exist (the run has {t.count})", file=sys.stderr)
                return 2
            pub.publish(sense(t, args.robot, args.r_d), t.header.sample_time_ns)
        print(f"neighbor_sensor: published {pub.seq} samples", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
