"""A substituted Python sensor gives the reference digest.

robot 0's neighbours come from examples/python/neighbor_sensor.py (on swarm-client) instead of
the simulated relative sensor; in lock-step the run is bit-identical to the in-process reference,
`swarm sim`, so the trajectory digests are equal.
"""

import json
import subprocess
import sys
from pathlib import Path

SENSOR = Path(__file__).resolve().parents[1] / "python" / "neighbor_sensor.py"
SETTINGS = {"duration_s": 4.0, "timing.lockstep_input_timeout_s": 60.0}


def test_the_python_sensor_gives_swarm_sims_digest(swarm_run, swarm_bin):
    sets = [a for k, v in SETTINGS.items() for a in ("--set", f"{k}={v}")]
    sim = subprocess.run([swarm_bin, "sim", "paper-sim", "--json", *sets], capture_output=True, text=True, check=True)
    reference = json.loads(sim.stdout)["trajectory_digest"]

    run = swarm_run("paper-sim", mode="lockstep", external=["neighbors:0"], set=SETTINGS)
    sensor = subprocess.Popen(
        [sys.executable, str(SENSOR), "--domain", run.domain, "--robot", "0", "--wait", "120"],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        summary = run.wait(timeout_s=600)
        _, err = sensor.communicate(timeout=60)  # it leaves when the world does
    finally:
        sensor.kill()
    assert sensor.returncode == 0, err
    assert "published" in err, err
    assert summary["trajectory_digest"] == reference, err
    run.expect("collisions==0")
    agent = run.stats("robot_agent-0")
    assert agent["node"]["neighbors"]["rejected"] == 0, agent
