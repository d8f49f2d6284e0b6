"""End-to-end p99 under a bound, in realtime.

Realtime figures depend on the machine and its load, and a test must not: the bound here is a
sanity bound, 100 control periods (2 s), that a working run meets even on a loaded 2-core VM
(figures there are in docs/PERFORMANCE.md: milliseconds). The measured p99 is reported, as a
JUnit property `end_to_end_p99_us` (pytest --junitxml) and on stdout; a lab that wants a tight
bound sets its own on its own machine, e.g. `run.expect("end_to_end.p99_us<1500")`.
"""

BOUND_US = 2_000_000


def test_end_to_end_p99_is_under_the_bound(swarm_run, record_property):
    run = swarm_run("paper-sim", mode="realtime", set={"duration_s": 3.0})
    run.wait(timeout_s=300)
    p99 = run.latency()["end_to_end"]["p99_us"]
    record_property("end_to_end_p99_us", p99)
    print(f"end_to_end.p99_us = {p99}")
    run.expect(f"end_to_end.p99_us<{BOUND_US},collisions==0")
