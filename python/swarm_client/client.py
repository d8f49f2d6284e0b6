"""Domain, publishers and subscribers of a swarm run, with the contract's rules built in.

Everything here follows docs/CONTRACT.md: the domain's prefix and root path, each stream's
service name and QoS (from the generated `msgs` module, i.e. the runtime's one layout table), one
publisher per service, the wake-up `notify()` after every sample, the header stamps (`seq` from 0
per publisher, `source` = the robot, `publish_time_ns` = CLOCK_MONOTONIC; you give
`sample_time_ns`), the start rule (create publishers, then wait for `swarm/run/info`) and the end
rule (the stream's publisher left).
"""

import ctypes
import gc
import math
import time

import iceoryx2 as iox2

from . import msgs as m


class SwarmError(Exception):
    """A contract rule or an iceoryx2 call failed; the message says which and what to do."""


class StreamTaken(SwarmError):
    """The stream's service has its one publisher already (another process publishes it)."""


class RunEnded(SwarmError):
    """The stream's publisher left: the run is over (the end rule)."""


# stream name -> (payload class, QoS dict, per robot)
STREAMS = {
    "truth": (m.Truth, m.TRUTH_QOS, False),
    "odometry": (m.Odometry, m.ODOMETRY_QOS, True),
    "neighbors": (m.Neighbors, m.NEIGHBORS_QOS, True),
    "command": (m.Command, m.COMMAND_QOS, True),
    "run_info": (m.RunInfo, m.RUN_INFO_QOS, False),
    "recorder_progress": (m.RecorderProgress, m.RECORDER_PROGRESS_QOS, False),
}
# streams an outside program may publish (`[[streams]]` / `swarm run --external STREAM:ROBOTS`)
PUBLISHABLE = ("odometry", "neighbors", "command")


def service_name(stream: str, robot=None) -> str:
    """The iceoryx2 service of `stream` (of robot `robot` for the per-robot streams)."""
    if stream not in STREAMS:
        raise ValueError(f"unknown stream {stream!r}: use one of {', '.join(STREAMS)}")
    per_robot = STREAMS[stream][2]
    if per_robot:
        if robot is None:
            raise ValueError(f"stream {stream!r} is per robot: give the robot index")
        return m.robot_service(int(robot), stream)
    if robot is not None:
        raise ValueError(f"stream {stream!r} is swarm-wide: give no robot index")
    return {
        "truth": m.TRUTH_SERVICE,
        "run_info": m.RUN_INFO_SERVICE,
        "recorder_progress": m.RECORDER_PROGRESS_SERVICE,
    }[stream]


def _copy(sample, cls):
    out = cls()
    ctypes.memmove(ctypes.addressof(out), sample.payload_ptr, ctypes.sizeof(cls))
    sample.delete()  # hand the chunk back at once (at most 2 may be held)
    return out


def _duration(seconds: float):
    return iox2.Duration.from_millis(max(0, int(seconds * 1000)))


class Domain:
    """The run's iceoryx2 domain, joined as an outside program (one iceoryx2 node).

    `Domain("demo")` = iceoryx2's built-in default config with `global.prefix` `swarm_demo.` and
    `global.root-path` `/dev/shm/iox2/swarm_demo/`, signal handling off. Use it as a context
    manager, or call `close()`: it deletes every port it made, then the node.
    """

    def __init__(self, name: str = m.DEFAULT_DOMAIN, node_name: str = "swarm_client"):
        m.check_layout()
        m.validate_domain(name)
        self.name = name
        self.prefix = m.domain_prefix(name)
        self.root = m.domain_root(name)
        self._ports = []
        self._wrappers = []
        try:
            self.node = m.create_node(name, node_name)
        except Exception as e:  # iceoryx2's errors have no common base class
            raise SwarmError(f"cannot join domain {name!r} as node {node_name!r}: {e}") from e

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        for p in reversed(self._ports):
            try:
                p.delete()
            except Exception:
                pass
        self._ports.clear()
        for w in self._wrappers:  # their port factories keep the services open
            w._svc = w._event = None
        self._wrappers.clear()
        self.node = None  # iceoryx2's Python node has no delete(): dropping it removes it
        gc.collect()

    def _pubsub(self, stream, robot):
        cls, qos, _ = STREAMS[stream]
        name = service_name(stream, robot)
        try:
            svc = m.open_pubsub(self.node, name, cls, qos)
            event = m.open_event(self.node, name)
        except Exception as e:
            raise SwarmError(
                f"cannot open {name} in domain {self.name!r}: {e} (is another iceoryx2 version or QoS in use?)"
            ) from e
        return name, cls, svc, event

    def publisher(self, stream: str, robot: int) -> "Publisher":
        """Robot `robot`'s `stream` (odometry | neighbors | command) as its one publisher."""
        if stream not in PUBLISHABLE:
            raise ValueError(f"stream {stream!r} cannot come from an outside program: use one of {PUBLISHABLE}")
        return Publisher(self, stream, robot)

    def subscriber(self, stream: str, robot=None) -> "Subscriber":
        """A subscriber of `stream` (and a listener on its wake-up event)."""
        return Subscriber(self, stream, robot)

    def wait_run_info(self, timeout_s: float = 60.0):
        """The run's `swarm/run/info` (`msgs.RunInfo`: t0, dt, T, total steps, r_d, robots,
        mode). Create your publishers first: `swarm run` publishes it once every outside stream
        has its publisher. Raises TimeoutError if none came within `timeout_s`."""
        sub = self.subscriber("run_info")
        try:
            got = sub.wait_latest(timeout_s)
        finally:
            sub.close()
        if got is None:
            raise TimeoutError(
                f"no {m.RUN_INFO_SERVICE} in domain {self.name!r} within {timeout_s} s: "
                f"is `swarm run --domain {self.name}` running, with this program's streams external?"
            )
        return got


class Publisher:
    """One stream's publisher: checks each sample, stamps its header, sends it, wakes the reader."""

    def __init__(self, domain: Domain, stream: str, robot: int):
        self.stream, self.robot = stream, int(robot)
        self.service, self.payload, self._svc, self._event = domain._pubsub(stream, robot)
        domain._wrappers.append(self)
        try:
            self._pub = m.create_publisher(self._svc)
        except iox2.PublisherCreateError as e:
            raise StreamTaken(
                f"{self.service} already has its one publisher ({e}): is robot {robot}'s {stream} "
                f"stream external in the run (swarm run --external {stream}:{robot})?"
            ) from e
        domain._ports.append(self._pub)
        self._notifier = self._event.notifier_builder().create()
        domain._ports.append(self._notifier)
        self.seq = 0

    def publish(self, sample, sample_time_ns=None) -> None:
        """Checks `sample` (finite numbers, `count` <= 32, known flags), zeroes its padding
        and the table past `count`, stamps `seq`, `source` and `publish_time_ns`, sends it and
        notifies. `sample_time_ns` (or the sample's own `header.sample_time_ns`) is the
        simulated time it describes: the truth's time it was computed from, a command's tick."""
        if not isinstance(sample, self.payload):
            raise TypeError(f"{self.service} carries {self.payload.__name__}, not {type(sample).__name__}")
        if sample_time_ns is not None:
            sample.header.sample_time_ns = int(sample_time_ns)
        _check(sample)
        sample.header.seq = self.seq
        sample.header.source = self.robot
        sample.header._pad = 0
        sample.header.publish_time_ns = time.monotonic_ns()  # CLOCK_MONOTONIC on Linux
        self.publish_raw(sample)

    def publish_raw(self, sample) -> None:
        """Sends `sample` exactly as given (no checks, no stamps), then notifies: for tests of
        malformed input. `seq` still counts it."""
        self._pub.send_copy(sample)
        self._notifier.notify()
        self.seq += 1

    def placeholder(self, sample_time_ns: int) -> None:
        """Neighbours only: "nothing for this tick" (count 0, truncated = NEIGHBORS_PLACEHOLDER),
        what the simulated sensor sends for a dropped sample: the agent passes the tick on its
        last sample, and brakes once the stream has been silent for 3 ticks."""
        if self.stream != "neighbors":
            raise ValueError("placeholder() is for a neighbors stream")
        n = m.Neighbors()
        n.truncated = m.NEIGHBORS_PLACEHOLDER
        self.publish(n, sample_time_ns)


def _finite(values, what):
    for v in values:
        if not math.isfinite(v):
            raise ValueError(f"{what} is {v}: every number of a sample must be finite")


def _check(s) -> None:
    if isinstance(s, m.Neighbors):
        if s.count > m.NEIGHBOR_CAPACITY:
            raise ValueError(f"Neighbors.count {s.count} > NEIGHBOR_CAPACITY ({m.NEIGHBOR_CAPACITY})")
        for k in range(s.count):
            _finite((*s.rel[k].p, *s.rel[k].v), f"Neighbors.rel[{k}]")
        rest = (m.NEIGHBOR_CAPACITY - s.count) * ctypes.sizeof(m.NeighborRel)
        ctypes.memset(ctypes.addressof(s.rel) + s.count * ctypes.sizeof(m.NeighborRel), 0, rest)
    elif isinstance(s, m.Odometry):
        _finite((*s.p_hat, *s.v_hat), "Odometry.p_hat/v_hat")
        if s.flags not in (0, m.FLAG_ACTIVE):
            raise ValueError(f"Odometry.flags {s.flags}: use 0 or FLAG_ACTIVE")
        s._pad = 0
    elif isinstance(s, m.Command):
        _finite((*s.a_c, *s.v_c), "Command.a_c/v_c")
        if s.flags not in (0, m.FLAG_FALLBACK_BRAKE, m.FLAG_FALLBACK_HOLD, m.FLAG_NO_COMMAND):
            raise ValueError(f"Command.flags {s.flags}: use 0, FLAG_FALLBACK_BRAKE, FLAG_FALLBACK_HOLD or FLAG_NO_COMMAND")
        s._pad = 0


class Subscriber:
    """A subscriber of one stream with a listener on its wake-up event. Samples come out as
    copies (the shared-memory chunk goes back at once)."""

    def __init__(self, domain: Domain, stream: str, robot=None):
        self.stream, self.robot = stream, robot
        self.service, self.payload, self._svc, self._event = domain._pubsub(stream, robot)
        domain._wrappers.append(self)
        self._sub = self._svc.subscriber_builder().create()
        domain._ports.append(self._sub)
        self._listener = self._event.listener_builder().create()
        domain._ports.append(self._listener)
        self._domain = domain
        self._seen_publisher = False
        self._last_tick = None

    def close(self) -> None:
        for p in (self._listener, self._sub):
            if p in self._domain._ports:
                self._domain._ports.remove(p)
                p.delete()
        if self in self._domain._wrappers:
            self._domain._wrappers.remove(self)
        self._svc = self._event = None

    def receive(self):
        """The oldest unread sample, or None."""
        s = self._sub.receive()
        return None if s is None else _copy(s, self.payload)

    def drain(self):
        """Every unread sample, oldest first."""
        out = []
        while True:
            s = self.receive()
            if s is None:
                return out
            out.append(s)

    def wait(self, timeout_s: float) -> None:
        """Sleeps until a wake-up came or `timeout_s` passed."""
        self._listener.timed_wait(_duration(timeout_s))

    def wait_latest(self, timeout_s: float):
        """The newest sample, waiting up to `timeout_s` for one; None if none came."""
        deadline = time.monotonic() + timeout_s
        while True:
            got = self.drain()
            if got:
                return got[-1]
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.wait(min(left, 0.1))

    def publisher_alive(self) -> bool:
        """The stream has a publisher now."""
        alive = self._svc.dynamic_config.number_of_publishers > 0
        self._seen_publisher |= alive
        return alive

    def next_tick(self, control_period_ns: int, timeout_s: float = 60.0):
        """The sample of the next control tick (sample time a multiple of T, later than the last
        one returned), each tick once: a lock-step world waits at that tick for you. Returns None
        on timeout; raises RunEnded once the stream's publisher, seen before, has left."""
        if control_period_ns <= 0:
            raise ValueError("control_period_ns must be positive (take it from the run's RunInfo)")
        return self._next(control_period_ns, timeout_s)

    def next_sample(self, timeout_s: float = 60.0):
        """The newest sample later than the last one returned (older unread ones are skipped):
        what a sensor answers, in lock-step and realtime alike. None on timeout; RunEnded once
        the stream's publisher, seen before, has left."""
        return self._next(1, timeout_s)

    def _next(self, period_ns, timeout_s):
        deadline = time.monotonic() + timeout_s
        while True:
            newest = None
            for s in self.drain():
                at = s.header.sample_time_ns
                if at % period_ns == 0 and (self._last_tick is None or at > self._last_tick):
                    newest = s
            if newest is not None:
                self._seen_publisher = True
                self._last_tick = newest.header.sample_time_ns
                return newest
            seen = self._seen_publisher
            if not self.publisher_alive() and seen:
                raise RunEnded(f"{self.service} has no publisher any more: the run is over")
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.wait(min(left, 0.1))

    def ticks(self, control_period_ns: int, timeout_s: float = 60.0):
        """Each control tick's sample until the run ends (a generator); TimeoutError if a tick
        takes longer than `timeout_s`."""
        while True:
            try:
                s = self.next_tick(control_period_ns, timeout_s)
            except RunEnded:
                return
            if s is None:
                raise TimeoutError(f"no new tick on {self.service} within {timeout_s} s")
            yield s
