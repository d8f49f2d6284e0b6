"""The pytest plugin stops its runs on teardown: after a passing, a failing and an interrupted
test, no process of the run and no file of its domain is left (inner pytest sessions, run by
pytester in a subprocess)."""

import json

import pytest

from swarm_client import SwarmError, find_swarm
from swarm_client.launcher import _alive, domain_files

pytest_plugins = ["pytester"]

INNER = """
import json, os
def test_inner(swarm_run):
    run = swarm_run("paper-sim", mode="lockstep", external=["neighbors:0"], set={{"duration_s": 2.0}})
    with open(os.environ["SWARM_PLUGIN_PROBE"], "w") as f:
        json.dump({{"domain": run.domain, "pid": run.pid}}, f)
    {body}
"""


@pytest.fixture
def swarm_binary():
    try:
        return find_swarm()
    except SwarmError as e:
        pytest.skip(str(e))


@pytest.mark.parametrize(
    "body, outcome",
    [
        ("assert run.running()", "passed"),
        ("assert False, 'the test failed'", "failed"),
        ("raise KeyboardInterrupt", "interrupted"),
    ],
)
def test_a_run_is_stopped_and_cleaned_up(request, pytester, monkeypatch, swarm_binary, tmp_path, body, outcome):
    probe = tmp_path / "probe.json"
    monkeypatch.setenv("SWARM_PLUGIN_PROBE", str(probe))
    pytester.makepyfile(INNER.format(body=body))
    # installed, the plugin loads by its entry point; from the source tree, by name
    load = [] if request.config.pluginmanager.has_plugin("swarm") else ["-p", "swarm_client.pytest_plugin"]
    res = pytester.runpytest_subprocess(*load, "--swarm-bin", swarm_binary)
    text = res.stdout.str() + res.stderr.str()
    if outcome == "interrupted":
        assert "KeyboardInterrupt" in text, text
    else:
        res.assert_outcomes(**{outcome: 1})
    seen = json.loads(probe.read_text())
    assert not _alive(seen["pid"]), f"swarm run (pid {seen['pid']}) still runs"
    assert domain_files(seen["domain"]) == [], text
