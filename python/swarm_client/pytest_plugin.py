"""pytest plugin of swarm-client (entry point `pytest11: swarm`): swarm runs as fixtures.

    def test_no_collision(swarm_run):
        run = swarm_run("paper-sim", mode="lockstep", set={"duration_s": 2})
        run.wait()
        run.expect("collisions==0")

Fixtures: `swarm_run` (a factory: starts `swarm run` in a domain and run directory of the test's
own, stops it on teardown and fails the test if a process or a /dev/shm file of the run is left),
`swarm_domain` (the test's domain name), `swarm_lockstep` (a factory of `Stepper`: the test as
robot i's neighbour sensor, tick by tick). Option `--swarm-bin PATH` (else `$SWARM_BIN`, else
`swarm` on the PATH). Each test gets its own domain (`p<pid>-<n>`), so `pytest -n 2`
(pytest-xdist) runs tests in parallel.
"""

import atexit
import itertools
import os

import pytest

from . import msgs as m
from .client import RunEnded
from .launcher import SwarmRun, find_swarm
from .sensing import sense

_counter = itertools.count()
_live_runs = []


@atexit.register
def _stop_leftover_runs():  # an interrupted session: never leave a run behind
    for r in list(_live_runs):
        r.stop()


def pytest_addoption(parser):
    parser.addoption("--swarm-bin", default=None, help="the swarm binary (default: $SWARM_BIN, else swarm on the PATH)")


def _domain_name() -> str:
    # domain names have at most 20 characters (iceoryx2's socket path length)
    return f"p{os.getpid()}-{next(_counter)}"[: m.MAX_DOMAIN_LEN]


@pytest.fixture
def swarm_bin(request) -> str:
    """The `swarm` binary the runs use."""
    return find_swarm(request.config.getoption("--swarm-bin"))


@pytest.fixture
def swarm_domain() -> str:
    """A domain name of this test's own."""
    return _domain_name()


@pytest.fixture
def swarm_run(request, swarm_bin, tmp_path):
    """A factory `swarm_run(scenario="paper-sim", mode="lockstep", external=[...], set={...},
    faults={...}, record=False, args=[...])` -> a started `SwarmRun`. Every run it started is
    stopped on teardown (SIGINT, as Ctrl-C: the launcher stops its children and removes the
    domain's files), also when the test failed or was interrupted; the teardown fails if a
    process of the run or a file of its domain under /dev/shm is left."""
    runs = []

    def start(scenario="paper-sim", **kw):
        n = len(runs)
        kw.setdefault("domain", _domain_name())
        kw.setdefault("out", tmp_path / f"run{n}")
        run = SwarmRun(scenario, swarm=swarm_bin, **kw).start()
        runs.append(run)
        _live_runs.append(run)
        return run

    yield start
    problems = []
    for run in runs:
        run.stop()
        _live_runs.remove(run)
        left = run.leftovers()
        if left:
            problems.append(f"run in domain {run.domain} left {left}")
    if problems:
        pytest.fail("; ".join(problems), pytrace=False)


class Stepper:
    """A lock-step run stepped tick by tick by the test, which is robot `robot`'s neighbour
    sensor (the run must have `external=["neighbors:<robot>"]`): the world waits at each
    control tick until the test answered it.

        steps = swarm_lockstep(run, robot=0)
        truth = steps.next_tick()            # the truth of tick k (the world waits here)
        steps.answer(truth)                  # the neighbour set swarm sim's sensor computes
        steps.answer(truth, fault="dropout") # or a fault by name: dropout | nan | ahead
        cmd = steps.command(truth)           # robot's command for that tick (flags, a_c)
    """

    FAULTS = ("dropout", "nan", "ahead")

    def __init__(self, run: SwarmRun, robot: int = 0, timeout_s: float = 120.0):
        self.run, self.robot, self.timeout_s = run, robot, timeout_s
        d = run.client(f"stepper-{robot}")
        self.neighbors = d.publisher("neighbors", robot)  # first: the start waits for it
        self.truth = d.subscriber("truth")
        self.commands = d.subscriber("command", robot)
        self.info = d.wait_run_info(timeout_s)
        self._pending = {}

    def next_tick(self):
        """The truth of the next control tick; RunEnded when the run is over."""
        t = self.truth.next_tick(self.info.control_period_ns, self.timeout_s)
        if t is None:
            raise TimeoutError(f"no tick within {self.timeout_s} s; log:\n{self.run.log()[-2000:]}")
        return t

    def answer(self, truth, fault=None):
        """Publishes robot's neighbour set of this truth: the exact set (`fault=None`), or a
        fault by name: `dropout` (the placeholder "nothing this tick", as the simulated
        sensor's `sensor_dropout`), `nan` (a NaN neighbour: rejected by the agent), `ahead` (a
        stamp 1 s ahead: rejected)."""
        t = truth.header.sample_time_ns
        if fault is None:
            self.neighbors.publish(sense(truth, self.robot, self.info.r_d), t)
        elif fault == "dropout":
            self.neighbors.placeholder(t)
        elif fault in ("nan", "ahead"):
            n = sense(truth, self.robot, self.info.r_d)
            n.header.seq, n.header.source = self.neighbors.seq, self.robot
            n.header.sample_time_ns = t + (1_000_000_000 if fault == "ahead" else 0)
            if fault == "nan":
                n.count = max(n.count, 1)
                n.rel[0].p[0] = float("nan")
            self.neighbors.publish_raw(n)
        else:
            raise ValueError(f"unknown fault {fault!r}: use one of {self.FAULTS}")

    def command(self, truth):
        """Robot's command for the tick of `truth` (waits for it)."""
        t = truth.header.sample_time_ns
        while t not in self._pending:
            got = self.commands.drain()
            for c in got:
                self._pending[c.header.sample_time_ns] = c
            if t in self._pending:
                break
            if not self.commands.publisher_alive() and not got:
                raise RunEnded(f"robot {self.robot}'s agent left before its command of t = {t} ns")
            self.commands.wait(0.1)
        return self._pending.pop(t)

    def ticks(self):
        """Each tick's truth until the run ends (a generator)."""
        while True:
            try:
                yield self.next_tick()
            except RunEnded:
                return


@pytest.fixture
def swarm_lockstep():
    """A factory `swarm_lockstep(run, robot=0)` -> `Stepper` (see its docs)."""
    return Stepper
