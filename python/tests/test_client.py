"""Domain, Publisher, Subscriber and the neighbour rule over a real iceoryx2 domain of the test's
own (no run needed): the stamps, the checks, the one-publisher rule, ticks, the end rule."""

import math
import os
import shutil
import time

import pytest

from swarm_client import Domain, RunEnded, StreamTaken, msgs as m, sense, service_name
from swarm_client.launcher import domain_files, toml_value


@pytest.fixture
def domain(request):
    name = f"u{os.getpid()}-{abs(hash(request.node.name)) % 10**6}"
    yield name
    # no launcher here to clean the domain up: its root directory and iceoryx2's node registry
    shutil.rmtree(m.domain_root(name), ignore_errors=True)
    for f in domain_files(name):
        assert f.endswith(".global_mgmt"), f"a service of the test outlived its nodes: {f}"
        os.remove(f)


def test_the_domain_rule_of_the_contract(domain):
    with Domain(domain, "t") as d:
        assert d.prefix == f"swarm_{domain}." and d.root == f"/dev/shm/iox2/swarm_{domain}/"
    for bad in ("", "a/b", "x" * 21, "näme"):
        with pytest.raises(ValueError, match="invalid domain name"):
            Domain(bad)


def test_service_names():
    assert service_name("truth") == "swarm/world/truth"
    assert service_name("command", 7) == "swarm/robot/7/command"
    assert service_name("run_info") == "swarm/run/info"
    for args, msg in ((("truth", 1), "swarm-wide"), (("odometry",), "per robot"), (("speed", 0), "unknown stream")):
        with pytest.raises(ValueError, match=msg):
            service_name(*args)
    with pytest.raises(ValueError, match="out of range"):
        service_name("neighbors", m.MAX_ROBOTS)


def test_a_published_sample_is_checked_stamped_and_woken(domain):
    with Domain(domain, "t") as d:
        pub = d.publisher("neighbors", 3)
        sub = d.subscriber("neighbors", 3)
        n = m.Neighbors()
        n.count = 1
        n.rel[0].p[0] = 0.5
        n.rel[5].p[0] = 9.0  # past count: zeroed
        before = time.monotonic_ns()
        pub.publish(n, 20_000_000)
        pub.placeholder(40_000_000)
        samples = sub.drain()  # delivered at send: the subscriber was there
        assert [s.header.seq for s in samples] == [0, 1]
        assert [s.header.sample_time_ns for s in samples] == [20_000_000, 40_000_000]
        assert all(s.header.source == 3 and s.header.publish_time_ns >= before for s in samples)
        assert (samples[0].count, samples[0].rel[0].p[0], samples[0].rel[5].p[0]) == (1, 0.5, 0.0)
        assert samples[1].truncated == m.NEIGHBORS_PLACEHOLDER and samples[1].count == 0
        assert pub.seq == 2


def test_the_first_sample_has_seq_0_and_a_clean_table(domain):
    with Domain(domain, "t") as d:
        pub = d.publisher("neighbors", 0)
        sub = d.subscriber("neighbors", 0)
        n = m.Neighbors()
        n.count = 1
        n.rel[0].v[1] = -1.25
        n.rel[1].p[0] = 3.0
        pub.publish(n, 0)
        s = sub.wait_latest(5.0)
        assert (s.header.seq, s.header.source, s.count, s.rel[0].v[1], s.rel[1].p[0]) == (0, 0, 1, -1.25, 0.0)


def test_bad_samples_are_refused_before_sending(domain):
    with Domain(domain, "t") as d:
        cmd = d.publisher("command", 1)
        c = m.Command()
        c.a_c[0] = math.nan
        with pytest.raises(ValueError, match="finite"):
            cmd.publish(c, 0)
        c.a_c[0] = 0.0
        c.flags = 2  # reserved
        with pytest.raises(ValueError, match="flags"):
            cmd.publish(c, 0)
        nb = d.publisher("neighbors", 1)
        n = m.Neighbors()
        n.count = m.NEIGHBOR_CAPACITY + 1
        with pytest.raises(ValueError, match="NEIGHBOR_CAPACITY"):
            nb.publish(n, 0)
        with pytest.raises(TypeError, match="carries Neighbors"):
            nb.publish(m.Command(), 0)
        with pytest.raises(ValueError, match="outside program"):
            d.publisher("truth", None)
        assert (cmd.seq, nb.seq) == (0, 0)


def test_one_publisher_per_stream(domain):
    with Domain(domain, "a") as a, Domain(domain, "b") as b:
        a.publisher("odometry", 2)
        with pytest.raises(StreamTaken, match="already has its one publisher"):
            b.publisher("odometry", 2)


def test_ticks_come_once_each_and_end_with_the_publisher(domain):
    with Domain(domain, "reader") as r:
        sub = r.subscriber("odometry", 0)
        w = Domain(domain, "world")
        pub = w.publisher("odometry", 0)
        for t_ms in (0, 1, 2, 20, 21):
            o = m.Odometry()
            o.flags = m.FLAG_ACTIVE
            pub.publish(o, t_ms * 1_000_000)
        assert sub.next_tick(20_000_000, 5.0).header.sample_time_ns == 20_000_000  # newest tick
        assert sub.next_tick(20_000_000, 0.2) is None  # 21 ms is no tick, 0 and 20 are taken
        w.close()
        with pytest.raises(RunEnded):
            sub.next_tick(20_000_000, 5.0)


def truth_of(points, active=None):
    t = m.Truth()
    t.count = len(points)
    for j, (x, y) in enumerate(points):
        t.robots[j].p[0], t.robots[j].p[1] = x, y
        t.robots[j].v[0] = float(j)
        t.robots[j].active = m.FLAG_ACTIVE if active is None or active[j] else 0
    return t


def test_the_neighbour_rule():
    t = truth_of([(0, 0), (3, 0), (1, 0), (0, 1), (5, 5), (0.5, 0)], active=[1, 1, 1, 1, 1, 0])
    n = sense(t, 0, 3.0)
    # within r_d (3.0 is in), inactive robot 5 left out, nearest first, ties by index (2 and 3)
    assert n.count == 3 and n.truncated == 0
    assert [(n.rel[k].p[0], n.rel[k].p[1]) for k in range(3)] == [(-1.0, 0.0), (0.0, -1.0), (-3.0, 0.0)]
    assert n.rel[0].v[0] == -2.0  # v_i - v_j
    assert sense(t, 5, 3.0).count == 0  # an inactive robot senses nothing
    many = truth_of([(0.01 * j, 0) for j in range(40)])
    n = sense(many, 0, 1.0)
    assert (n.count, n.truncated) == (m.NEIGHBOR_CAPACITY, 39 - m.NEIGHBOR_CAPACITY)
    with pytest.raises(ValueError, match="does not exist"):
        sense(t, 6, 1.0)


def test_scenario_values_as_toml():
    assert toml_value(0.2) == "0.2" and toml_value(True) == "true" and toml_value("x") == '"x"'
    assert toml_value([{"robot": 2, "start_s": 1.0}]) == "[{ robot = 2, start_s = 1.0 }]"
    with pytest.raises(ValueError):
        toml_value(math.inf)
