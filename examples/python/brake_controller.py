#!/usr/bin/env python3
"""An outside controller for the swarm runtime, in Python, on the swarm-client package: robot
ROBOT's commands in place of its robot_agent (a `command = "external"` stream).

The law is the simplest there is, braking to a stop and holding there (a_c = -K_V * v_hat,
v_c = 0); put your own in `control()`. The package keeps the contract: the command service and
its QoS, the one publisher (the world takes robot ROBOT's commands only from this process), the
stamps, the wake-up, the checks (no NaN reaches the world), the run's start and end.

    swarm run --mode lockstep --external command:0 --domain demo &
    python3 examples/python/brake_controller.py --domain demo --robot 0

Each control tick t = k*T it answers robot ROBOT's odometry of t with the command for t
(header.sample_time_ns = t, the odometry it used in odom_seq / odom_*_time_ns); in lock-step the
world waits for it.
"""

import argparse
import signal
import sys

from swarm_client import Domain, RunEnded, StreamTaken, msgs

K_V = 2.0  # 1/s, the velocity gain
_stop = False


def _on_signal(_signum, _frame):
    global _stop
    _stop = True


def control(odom: msgs.Odometry, cmd: msgs.Command) -> None:
    """The control law: the tick's odometry in, the command out."""
    cmd.a_c[0] = -K_V * odom.v_hat[0]
    cmd.a_c[1] = -K_V * odom.v_hat[1]
    cmd.v_c[0] = cmd.v_c[1] = 0.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--domain", default=msgs.DEFAULT_DOMAIN, help="the run's domain (swarm run --domain)")
    ap.add_argument("--robot", type=int, default=0, help="the robot to command")
    ap.add_argument("--wait", type=float, default=60.0, help="seconds to wait for the run")
    args = ap.parse_args()
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    with Domain(args.domain, f"brake_controller-{args.robot}") as d:
        try:
            pub = d.publisher("command", args.robot)  # first: the run starts once it exists
        except StreamTaken as e:
            print(f"brake_controller: {e}", file=sys.stderr)
            return 2
        odom = d.subscriber("odometry", args.robot)
        try:
            info = d.wait_run_info(args.wait)
        except TimeoutError as e:
            print(f"brake_controller: {e}", file=sys.stderr)
            return 1
        print(f"brake_controller: commanding robot {args.robot}, T = {info.control_period_ns / 1e6} ms", file=sys.stderr)
        while not _stop:
            try:
                o = odom.next_tick(info.control_period_ns, 0.1)
            except RunEnded:
                break  # the world left: the run is over
            if o is None:
                continue
            cmd = msgs.Command()
            cmd.odom_seq = o.header.seq
            cmd.odom_sample_time_ns = o.header.sample_time_ns
            cmd.odom_publish_time_ns = o.header.publish_time_ns
            control(o, cmd)
            pub.publish(cmd, o.header.sample_time_ns)  # the tick the command is for
        print(f"brake_controller: sent {pub.seq} commands", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
